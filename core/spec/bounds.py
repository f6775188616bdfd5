"""Field checks and their bounds as data: the one source of every range and choice list.

`_int`, `_float` and `_choice` are the checks every core validator calls (core/spec/specs.py,
core/learning/learner.py, core/evaluation/evaluate.py); a bad value raises `SpecError` naming the field and its
allowed range. `Bound` is the same range as data: `Bound.check` calls those checks, so a table
of Bounds is what the validators enforce, and what the API documents (server/api/schemas/ is
generated from these tables; GET /api/presets serves them as `limits`).

`trace_bounds` reads the bounds off a validator that calls the checks with literal ranges
(LearnerParams, EvalConfig): while tracing, each check records (field, bound) before it
judges the value, and a probe value no check accepts stops the validator at each field in
turn. Checks the tracer cannot see (a list's length written as its own `if`) are found by
probing lengths; cross-field rules (`auxiliary < houses`) stay the validators' own.
"""

from __future__ import annotations

import contextvars
import dataclasses
import math
import numbers
import typing
from dataclasses import dataclass
from typing import Any

NAME_MAX = 64  # characters of a spec's name


class SpecError(ValueError):
    """A spec field is out of range. `field` is its dotted name, `message` the rest."""

    def __init__(self, field_name: str, message: str):
        self.field = field_name
        self.message = message
        super().__init__(f"{field_name}: {message}")

    def __reduce__(self):  # pickles (to and from worker processes) with both arguments
        return (type(self), (self.field, self.message))


@dataclass(frozen=True)
class Bound:
    """The allowed values of one field.

    kind: "int", "float" (finite), "choice" (one of `choices`), "bool", "text" (at most
    `max_length` characters) or "list" (`min_items`..`max_items` of `item`; an object list has
    no `item`). `nullable`: None is allowed too (it means "the default" or "off"). `hi_note`:
    the bound the validator tightens from another field (e.g. "at most houses - 1").
    """

    kind: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    nullable: bool = False
    max_length: int | None = None
    min_items: int | None = None
    max_items: int | None = None
    item: Bound | None = None
    hi_note: str = ""

    def check(self, name: str, value: Any, hi: float | None = None) -> Any:
        """Validate `value` (None when nullable) with the core's checks and messages; `hi` tightens the upper bound."""
        if value is None and self.nullable:
            return None
        top = self.hi if hi is None else hi
        if self.kind == "int":
            return _int(name, value, int(self.lo), None if top is None else int(top))
        if self.kind == "float":
            return _float(name, value, self.lo, top, self.lo_open)
        if self.kind == "choice":
            return _choice(name, value, self.choices)
        raise TypeError(f"Bound.check: no scalar check for kind {self.kind!r}")

    def text(self) -> str:
        """The range in words, as the checks' messages say it ("an integer in 0..5")."""
        if self.kind == "int":
            return f"an integer{_range(int(self.lo), None if self.hi is None else int(self.hi))}"
        if self.kind == "float":
            return f"a number{_frange(self.lo, self.hi, self.lo_open)}"
        if self.kind == "choice":
            return f"one of {', '.join(self.choices)}"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "text":
            return f"a string of at most {self.max_length} characters"
        n = f"{self.min_items or 0}..{self.max_items}" if self.max_items is not None else f">= {self.min_items or 0}"
        return f"a list of {n} items" + (f", each {self.item.text()}" if self.item else "")

    def as_dict(self) -> dict:
        """JSON for GET /api/presets: only what is set."""
        out: dict[str, Any] = {"kind": self.kind}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "kind" or v == f.default:
                continue
            out[f.name] = v.as_dict() if isinstance(v, Bound) else (list(v) if isinstance(v, tuple) else v)
        return out

    def pair(self) -> list:
        """[lo, hi] (a list: [min_items, max_items])."""
        return [self.min_items, self.max_items] if self.kind == "list" else [self.lo, self.hi]


# ---------------------------------------------------------------------------- the checks
_TRACE: contextvars.ContextVar[dict[str, Bound] | None] = contextvars.ContextVar("_TRACE", default=None)


def _record(name: str, bound: Bound) -> None:
    t = _TRACE.get()
    if t is not None:
        t.setdefault(name, bound)


def _int(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    _record(name, Bound("int", lo, hi))
    # numbers.Real, not int | float: numpy scalars (np.int64 from an array) are valid integers too.
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or (
        not math.isfinite(value) or not float(value).is_integer()
    ):
        raise SpecError(name, f"must be an integer{_range(lo, hi)}, got {value!r}")
    value = int(value)
    if value < lo or (hi is not None and value > hi):
        raise SpecError(name, f"must be an integer{_range(lo, hi)}, got {value}")
    return value


def _float(name: str, value: Any, lo: float, hi: float | None = None, lo_open: bool = False) -> float:
    _record(name, Bound("float", lo, hi, lo_open))
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise SpecError(name, f"must be a finite number{_frange(lo, hi, lo_open)}, got {value!r}")
    value = float(value)
    if value < lo or (lo_open and value == lo) or (hi is not None and value > hi):
        raise SpecError(name, f"must be a number{_frange(lo, hi, lo_open)}, got {value}")
    return value


def _range(lo, hi) -> str:
    return f" in {lo}..{hi}" if hi is not None else f" >= {lo}"


def _frange(lo, hi, lo_open) -> str:
    if hi is None:
        return f" {'>' if lo_open else '>='} {lo}"
    return f" in {'(' if lo_open else '['}{lo}, {hi}]"


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    _record(name, Bound("choice", choices=tuple(choices)))
    if value not in choices:
        raise SpecError(name, f"must be one of {', '.join(choices)}, got {value!r}")
    return value


# ---------------------------------------------------------------------------- tracing a validator
class _Probe:
    """A value no check accepts: validating it records its field's bound, then stops."""

    def __repr__(self) -> str:
        return "<probe>"

    def __eq__(self, other):  # never one of a choice list, whatever the list holds
        return other is self

    __hash__ = object.__hash__


PROBE = _Probe()
LIST_PROBE_MAX = 66  # list lengths probed; a list still accepted at this length has no upper bound


def trace_bounds(cls, validate=None, prefix: str = "", base=None) -> dict[str, Bound]:
    """{field: Bound} of a dataclass spec, read off its validator (`validate(instance)`, default
    `instance.validate(prefix)`) by varying one field of `base` (default `cls()`) at a time.
    A field the validator never checks gets its kind from its type (bool, text); a field it
    checks with its own code and no check (an object, a custom list) gets none: left out."""
    validate = validate or (lambda obj: obj.validate(prefix))
    base = cls() if base is None else base
    hints = typing.get_type_hints(cls)
    out: dict[str, Bound] = {}

    def run(**kw) -> tuple[dict[str, Bound], Exception | None]:
        trace: dict[str, Bound] = {}
        token = _TRACE.set(trace)
        try:
            validate(dataclasses.replace(base, **kw))
            return trace, None
        except Exception as e:  # noqa: BLE001 - a probe may trip any check (None is not iterable, ...): refused
            return trace, e
        finally:
            _TRACE.reset(token)

    for f in dataclasses.fields(cls):
        name = f"{prefix}.{f.name}" if prefix else f.name
        default = getattr(base, f.name)
        nullable = default is None or run(**{f.name: None})[1] is None
        if isinstance(default, tuple | list):
            lengths, item = [], None
            for k in range(LIST_PROBE_MAX + 1):
                trace, err = run(**{f.name: (PROBE,) * k})
                if k == 0:
                    ok = err is None or getattr(err, "field", None) != name
                else:
                    item = item or trace.get(f"{name}[0]")
                    ok = f"{name}[0]" in trace
                if ok:
                    lengths.append(k)
            if lengths and item is not None:
                top = None if lengths[-1] == LIST_PROBE_MAX else lengths[-1]
                out[f.name] = Bound("list", min_items=lengths[0], max_items=top, item=item, nullable=nullable)
            continue
        bound = run(**{f.name: PROBE})[0].get(name)
        if bound is None:  # never checked: its type says what it holds (and whether None is meant)
            t = hints.get(f.name)
            args = set(typing.get_args(t)) or {t}
            nullable = default is None or type(None) in args
            if bool in args:
                bound = Bound("bool")
            elif str in args:
                bound = Bound("text")
            else:
                continue
        out[f.name] = dataclasses.replace(bound, nullable=nullable)
    return out
