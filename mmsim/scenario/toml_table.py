"""Reading one TOML table with typed getters: every problem is a `ScenarioError` naming the file and the
dotted key (`gains.k_A`, `disturbances[1].start`), so the command line can print one line and exit 2."""

from __future__ import annotations

import dataclasses
import difflib
import math
import operator
from collections.abc import Iterable
from typing import NoReturn, TypeVar

from mmsim.errors import ScenarioError

REQUIRED = object()  # default marker: the key must be present
_BOUNDS = {"gt": (">", operator.gt), "ge": (">=", operator.ge), "lt": ("<", operator.lt),
           "le": ("<=", operator.le)}
_TYPE_NAMES = {str: "a string", bool: "a boolean", int: "an integer", float: "a float",
               list: "an array", dict: "a table"}


def _type_name(value: object) -> str:
    return _TYPE_NAMES.get(type(value), "a date/time")


def _got(value: object) -> str:
    """The type and value as TOML spells them, for messages: `a boolean true`, `a string 'x'`."""
    shown = str(value).lower() if isinstance(value, bool) else repr(value)
    return f"{_type_name(value)} {shown}" if not isinstance(value, (dict, list)) else _type_name(value)


def suggestion(key: str, allowed: Iterable[str]) -> str | None:
    """The allowed key `key` most likely meant: the same letters in another case first (`v_a0` is `v_A0`, not
    `v_B0`), else the closest spelling, compared without case."""
    by_folded: dict[str, str] = {}
    for name in allowed:
        by_folded.setdefault(name.casefold(), name)
    folded = key.casefold()
    if folded in by_folded:
        return by_folded[folded]
    close = difflib.get_close_matches(folded, list(by_folded), n=1, cutoff=0.6)
    return by_folded[close[0]] if close else None


class Table:
    """One TOML table being read: typed getters that raise ScenarioError naming the dotted field."""

    def __init__(self, source: str, prefix: str, data: object, keys: Iterable[str] | None):
        self.source, self.prefix = source, prefix
        if not isinstance(data, dict):
            raise ScenarioError(source, prefix, f"must be a table, got {_type_name(data)}")
        self.data = data
        if keys is not None:
            self.allow(keys)

    def allow(self, keys: Iterable[str]) -> None:
        """Reject every key not in keys; the message suggests the closest allowed key and lists them all."""
        allowed = sorted(keys)
        for key in self.data:
            if key not in allowed:
                close = suggestion(key, allowed)
                hint = f"did you mean {close!r}? " if close else ""
                self.fail(key, f"unknown key; {hint}allowed keys here: {', '.join(allowed)}")

    def field(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, message: str) -> NoReturn:
        raise ScenarioError(self.source, self.field(key), message)

    def _absent(self, key: str, default: object) -> bool:
        """True when key is missing and has a default; raises when it is missing and required."""
        if key in self.data:
            return False
        if default is REQUIRED:
            self.fail(key, "missing (required)")
        return True

    def _number(self, key: str, value: object, bounds: dict[str, float]) -> float:
        """A finite int or float (not a bool) within bounds {gt|ge|lt|le: limit}."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {_got(value)}")
        try:
            x = float(value)
        except OverflowError:  # an integer beyond a double's range
            self.fail(key, f"must be a number within +-1.8e308, got an integer of {len(str(abs(value)))} digits")
        if not math.isfinite(x):
            self.fail(key, f"must be finite, got {x}")
        for op, limit in bounds.items():
            symbol, holds = _BOUNDS[op]
            if not holds(x, limit):
                self.fail(key, f"must be {symbol} {limit:g}, got {x}")
        return x

    def num(self, key: str, default: object = REQUIRED, **bounds: float) -> float | None:
        """A number within bounds (keywords gt, ge, lt, le); the default (may be None) if absent."""
        return default if self._absent(key, default) else self._number(key, self.data[key], bounds)

    def angle(self, key: str, default: object = REQUIRED) -> float | None:
        """An angle in degrees, as radians of the same direction in (-pi, pi] (a yaw of 1e12 degrees is a yaw)."""
        deg = self.num(key, default)
        return None if deg is None else math.radians(math.remainder(deg, 360.0))

    def vec(self, key: str, n: int, default: object = REQUIRED, **bounds: float) -> tuple | None:
        """An array of exactly n numbers, each within bounds (as `num`)."""
        return default if self._absent(key, default) else self._vector(key, self.data[key], n, bounds)

    def _vector(self, key: str, value: object, n: int, bounds: dict[str, float]) -> tuple:
        if not isinstance(value, list):
            self.fail(key, f"must be an array of {n} numbers, got {_got(value)}")
        if len(value) != n:
            self.fail(key, f"must be an array of {n} numbers, got {len(value)}")
        return tuple(self._number(f"{key}[{i}]", v, bounds) for i, v in enumerate(value))

    def _typed(self, key: str, default: object, kind: type, what: str) -> object:
        if self._absent(key, default):
            return default
        value = self.data[key]
        if type(value) is not kind:  # exact: a bool is not an int
            self.fail(key, f"must be {what}, got {_got(value)}")
        return value

    def points(self, key: str, n: int) -> tuple[tuple, ...]:
        """A required array of points, each an array of n numbers."""
        self._absent(key, REQUIRED)
        value = self.data[key]
        if not isinstance(value, list):
            self.fail(key, f"must be an array of [x, y, z] points, got {_type_name(value)}")
        return tuple(self._vector(f"{key}[{i}]", p, n, {}) for i, p in enumerate(value))

    def integer(self, key: str, default: object = REQUIRED, ge: int = 0, le: int | None = None) -> int:
        value = self._typed(key, default, int, "an integer")
        if value < ge:
            self.fail(key, f"must be >= {ge}, got {value}")
        if le is not None and value > le:
            self.fail(key, f"must be <= {le}, got an integer of {len(str(value))} digits" if value > 10**30
                      else f"must be <= {le}, got {value}")
        return value

    def text(self, key: str, default: object = REQUIRED) -> str:
        return self._typed(key, default, str, "a string")

    def flag(self, key: str, default: object = REQUIRED) -> bool:
        return self._typed(key, default, bool, "true or false")

    def choice(self, key: str, options: Iterable[str]) -> str:
        value, options = self.text(key), list(options)
        if value not in options:
            self.fail(key, f"unknown {key} {value!r}; one of: {', '.join(options)}")
        return value

    def sub(self, key: str, keys: Iterable[str] | None, required: bool = False) -> Table:
        """A sub-table ([key]); absent and not required: an empty one (all defaults)."""
        data = {} if self._absent(key, REQUIRED if required else {}) else self.data[key]
        return Table(self.source, self.field(key), data, keys)

    def array(self, key: str) -> list[Table]:
        """An array of tables ([[key]]), each as an unchecked Table (call `allow` on it)."""
        value = [] if self._absent(key, []) else self.data[key]
        if not isinstance(value, list):
            self.fail(key, f"must be an array of tables ([[{key}]]), got {_type_name(value)}")
        return [Table(self.source, f"{self.field(key)}[{i}]", v, None) for i, v in enumerate(value)]


# --- tables backed one-to-one by a dataclass of numbers ------------------------------------------


_T = TypeVar("_T")


def numbers(t: Table, cls: type[_T], nonnegative: Iterable[str] = (), at_most: dict[str, float] | None = None,
            at_least: dict[str, float] | None = None) -> _T:
    """cls(**keys of t): every field a number > 0, or >= 0 for those in nonnegative; at_most / at_least give
    fields an upper / lower bound (>= replaces the > 0)."""
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    t.allow(defaults)
    at_most, at_least = at_most or {}, at_least or {}

    def bounds(k: str) -> dict[str, float]:
        b = {"ge": at_least[k]} if k in at_least else ({"ge": 0.0} if k in nonnegative else {"gt": 0.0})
        return {**b, "le": at_most[k]} if k in at_most else b

    return cls(**{k: t.num(k, d, **bounds(k)) for k, d in defaults.items()})
