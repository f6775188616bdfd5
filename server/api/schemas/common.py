"""Bounded field types. Each rejects a bad value with a message naming the allowed
range ("must be an integer in 0..5, got 7"); the error handler prefixes the field."""

from __future__ import annotations

import contextlib
import math
from enum import StrEnum
from typing import Annotated, Any, Union

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, PlainSerializer
from pydantic import Tag as FormTag  # Tag below is a job's tag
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


def NamedChoice(name: str, values) -> Any:  # noqa: N802 - a type factory
    """One of `values`, as one named enum in the document: a generated client has one `name` class for
    every field that takes it (not an enum per field); the server reads the plain string."""
    enum = StrEnum(name, {v: v for v in values})
    return Annotated[enum, AfterValidator(str), PlainSerializer(str, return_type=str)]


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


FORM_TAGS: set[str] = set()  # the forms' tags, which a 422's field path leaves out (errors.py)
Form = tuple[str | None, type[BaseModel]]  # (the key whose presence picks the model, or None: any body; the model)


def _union(models: list[type[BaseModel]], choose) -> Any:
    """The models as one `oneOf` of named schemas, pydantic validating only the one `choose(value)` names
    (a callable discriminator: one error from the chosen form, not one per branch). Tagged by their
    names: CamelCase, never a field's name."""
    FORM_TAGS.update(m.__name__ for m in models)
    return Annotated[Union[tuple(Annotated[m, FormTag(m.__name__)] for m in models)],  # noqa: UP007 - a runtime tuple
                     Discriminator(choose)]


def _pick(table: tuple[Form, ...], data: dict) -> str:
    return next(m.__name__ for key, m in table if key is None or key in data)


def forms(*table: Form) -> Any:
    """One of a body's forms: the first model whose key is in the body (None: any body)."""
    models = [m for _, m in table]

    def choose(v: Any) -> str:
        if isinstance(v, BaseModel):  # serialising
            return type(v).__name__
        return _pick(table, v) if isinstance(v, dict) else models[-1].__name__  # its "must be an object"

    return _union(models, choose)


def forms_by(field: str, table: dict[str, tuple[Form, ...]]) -> Any:
    """One of the forms of `table[body[field]]` (the job kinds): an unknown or missing `field` is pydantic's
    union_tag_invalid / union_tag_not_found."""
    models = [m for fs in table.values() for _, m in fs]

    def choose(v: Any) -> str | None:
        if isinstance(v, BaseModel):
            return type(v).__name__
        if not isinstance(v, dict):
            return models[0].__name__  # its "must be an object"
        if field not in v:
            return None
        tag = v[field]
        return _pick(table[tag], v) if isinstance(tag, str) and tag in table else str(tag)

    return _union(models, choose)


class ErrorPublic(BaseModel):
    detail: str = Field(description="one line: the field, what is allowed, what was given")
    field: str | None = Field(None, description="dotted path of the offending field, if any")
    as_job: str | None = Field(None, description="a valid request beyond the work one request may do (a 422): "
                                                 "POST the same body to /api/jobs with this `kind` to compute it")
