"""Bounded field types. Each rejects a bad value with a message naming the allowed
range ("must be an integer in 0..5, got 7"); the error handler prefixes the field."""

from __future__ import annotations

import contextlib
import math
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field
from pydantic_core import PydanticCustomError

from core.spec.bounds import SpecError, _float, _frange, _int


class Strict(BaseModel):
    """Unknown fields are an error, not silently ignored."""

    model_config = ConfigDict(extra="forbid")


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def _core(check, kind: str, message=None):
    """A pydantic validator around a core check (core.spec.bounds): the same rule; the core's message, or
    `message(value)` (numbers printed short), the field named by the error handler. Text is read as
    a number first (query strings; lenient bodies)."""

    def validate(v: Any):
        if isinstance(v, str):
            with contextlib.suppress(ValueError):
                v = int(v.strip()) if kind == "int_range" else float(v.strip())
        try:
            return check(v)
        except SpecError as e:
            raise PydanticCustomError(kind, "{msg}", {"msg": message(v) if message else e.message}) from None

    return validate


def _int_check(lo: int, hi: int | None):
    return _core(lambda v: _int("", v, lo, hi), "int_range")


def _float_check(lo: float, hi: float | None, lo_open: bool):
    rng = _frange(_fmt(lo), None if hi is None else _fmt(hi), lo_open)  # the core's words, "[0, 1]" not "[0.0, 1.0]"

    def message(v) -> str:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return f"must be a finite number{rng}, got {v!r}"
        return f"must be a number{rng}, got {_fmt(v)}"

    return _core(lambda v: _float("", v, lo, hi, lo_open), "float_range", message)


def IntIn(lo: int, hi: int | None = None, description: str | None = None):  # noqa: N802 - a type factory
    return Annotated[int, Field(ge=lo, le=hi, description=description), BeforeValidator(_int_check(lo, hi))]


def FloatIn(lo: float, hi: float | None = None, *, lo_open: bool = False,  # noqa: N802
            description: str | None = None):
    bounds = {"gt": lo} if lo_open else {"ge": lo}
    return Annotated[float, Field(**bounds, le=hi, description=description),
                     BeforeValidator(_float_check(lo, hi, lo_open))]


def _bool_check(v: Any) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.lower() in ("true", "false", "1", "0"):
        return v.lower() in ("true", "1")
    raise PydanticCustomError("bool_type", "must be true or false, got {got}", {"got": repr(v)})


Bool = Annotated[bool, BeforeValidator(_bool_check)]

SEED_MAX = 2**63 - 1
MAX_ID = 10**12  # row ids
# 1..MAX_ID in decimal (leading zeros allowed, as int() reads them): what an id in a list may be
ID_PATTERN = f"0*[1-9][0-9]{{0,{len(str(MAX_ID)) - 2}}}|0*{MAX_ID}"
assert str(MAX_ID) == "1" + "0" * (len(str(MAX_ID)) - 1), "ID_PATTERN assumes MAX_ID is a power of ten"
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.:+/ -]*$"
Seed = IntIn(0, SEED_MAX, "random seed")
Label = Annotated[str, Field(max_length=64, description="free text, at most 64 characters")]
Tag = Annotated[str, Field(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_.:-]+$")]
PresetName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:-]+$")]


PATTERN_TEXT: dict[str, str] = {}  # pattern -> what it means, for the 422 message (errors.py)


def list_pattern(item: str, most: int | None = None, required: bool = False, text: str | None = None) -> str:
    """The regex of a comma-separated list of `item`s as the server reads it: spaces around items and
    empty parts ("1,,2") are skipped; `most` bounds the items, `required` asks for at least one.
    `text` is what a 422 says instead of the regex."""
    more = "*" if most is None else f"{{0,{most - 1}}}"
    body = f"(?:{item})(?: *,[ ,]*(?:{item})){more}[ ,]*"
    pattern = f"^[ ,]*{body}$" if required else f"^[ ,]*(?:{body})?$"
    if text:
        PATTERN_TEXT[pattern] = text
    return pattern


class ErrorPublic(BaseModel):
    detail: str = Field(description="one line: the field, what is allowed, what was given")
    field: str | None = Field(None, description="dotted path of the offending field, if any")
