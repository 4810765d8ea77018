"""Declarative schema leaves and their validation, shared by the airframe profiles
(``heliflight.profile``) and the law registry (``heliflight.control.registry``).

Every error names the file, the dotted key and what was expected (``ProfileError``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np


class ProfileError(ValueError):
    """A profile failed validation; the message names file, key and expectation."""


# --- schema leaves -------------------------------------------------------------------------


@dataclass(frozen=True)
class Num:
    lo: float = -math.inf
    hi: float = math.inf
    required: bool = True
    default: float | None = None

    def describe(self) -> str:
        return f"a number in [{self.lo:g}, {self.hi:g}]"

    def check(self, v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TypeError(self.describe())
        if not (math.isfinite(v) and self.lo <= v <= self.hi):
            raise ValueError(self.describe())
        return float(v)


@dataclass(frozen=True)
class Int:
    lo: int = -(2**31)
    hi: int = 2**31
    required: bool = True
    default: int | None = None

    def describe(self) -> str:
        return f"an integer in [{self.lo}, {self.hi}]"

    def check(self, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise TypeError(self.describe())
        if not self.lo <= v <= self.hi:
            raise ValueError(self.describe())
        return v


@dataclass(frozen=True)
class Str:
    choices: tuple[str, ...] = ()
    required: bool = True
    default: str | None = None

    def describe(self) -> str:
        return f"one of {list(self.choices)}" if self.choices else "a string"

    def check(self, v: Any) -> str:
        if not isinstance(v, str):
            raise TypeError(self.describe())
        if self.choices and v not in self.choices:
            raise ValueError(self.describe())
        return v


@dataclass(frozen=True)
class Bool:
    required: bool = True
    default: bool | None = None

    def describe(self) -> str:
        return "true or false"

    def check(self, v: Any) -> bool:
        if not isinstance(v, bool):
            raise TypeError(self.describe())
        return v


@dataclass(frozen=True)
class Arr:
    """A numeric list of fixed shape (``shape`` = (n,) or (rows, cols)); ``lo``/``hi`` per entry."""

    shape: tuple[int, ...]
    lo: float = -math.inf
    hi: float = math.inf
    required: bool = True
    default: Any = None

    def describe(self) -> str:
        dims = "x".join(str(s) for s in self.shape)
        return f"a {dims} list of numbers in [{self.lo:g}, {self.hi:g}]"

    def check(self, v: Any) -> np.ndarray:
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(self.describe()) from None
        if a.shape != self.shape or any(isinstance(x, bool) for x in np.ravel(np.array(v, dtype=object))):
            raise TypeError(self.describe())
        if not (np.all(np.isfinite(a)) and np.all(a >= self.lo) and np.all(a <= self.hi)):
            raise ValueError(self.describe())
        a.setflags(write=False)
        return a


@dataclass(frozen=True)
class Vec:
    """A numeric list of any length in [min_len, max_len]."""

    lo: float = -math.inf
    hi: float = math.inf
    min_len: int = 1
    max_len: int = 64
    required: bool = True
    default: Any = None

    def describe(self) -> str:
        return f"a list of {self.min_len}..{self.max_len} numbers in [{self.lo:g}, {self.hi:g}]"

    def check(self, v: Any) -> np.ndarray:
        if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
            raise TypeError(self.describe())
        a = np.array(v, dtype=float)
        if not (self.min_len <= a.size <= self.max_len and np.all(np.isfinite(a))):
            raise ValueError(self.describe())
        if not (np.all(a >= self.lo) and np.all(a <= self.hi)):
            raise ValueError(self.describe())
        a.setflags(write=False)
        return a


@dataclass(frozen=True)
class Map:
    """A mapping with fixed keys (``fields``); unknown keys are errors."""

    fields: Mapping[str, Any]
    required: bool = True
    default: Any = None

    def describe(self) -> str:
        return f"a mapping with keys {sorted(self.fields)}"


@dataclass(frozen=True)
class MapOf:
    """A mapping with free keys (restricted to ``keys`` when given), each value of ``value`` schema."""

    value: Any
    keys: tuple[str, ...] = ()
    required: bool = True
    default: Any = None

    def describe(self) -> str:
        return "a mapping" + (f" with keys among {list(self.keys)}" if self.keys else "")


class Section(Mapping[str, Any]):
    """A validated, read-only mapping that also allows attribute access (``s.mass_kg``)."""

    def __init__(self, data: Mapping[str, Any]):
        self._d = MappingProxyType(dict(data))

    def __getitem__(self, k: str) -> Any:
        return self._d[k]

    def __iter__(self):
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __getattr__(self, k: str) -> Any:
        try:
            return self._d[k]
        except KeyError:
            raise AttributeError(k) from None

    def __repr__(self) -> str:
        return f"Section({dict(self._d)!r})"


def _validate(schema: Any, value: Any, key: str, fname: str) -> Any:
    def fail(what: str, got: Any) -> ProfileError:
        shown = repr(got)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        return ProfileError(f"{fname}: key '{key}': expected {what}, got {shown}")

    if isinstance(schema, Map):
        if not isinstance(value, dict):
            raise fail(schema.describe(), value)
        unknown = sorted(set(value) - set(schema.fields))
        if unknown:
            raise ProfileError(
                f"{fname}: unknown key '{key + '.' if key else ''}{unknown[0]}'; allowed here: {sorted(schema.fields)}"
            )
        out = {}
        for k, sub in schema.fields.items():
            kk = f"{key}.{k}" if key else k
            if k not in value:
                if sub.required:
                    raise ProfileError(f"{fname}: missing key '{kk}': expected {sub.describe()}")
                out[k] = sub.default
                continue
            out[k] = _validate(sub, value[k], kk, fname)
        return Section(out)
    if isinstance(schema, MapOf):
        if not isinstance(value, dict):
            raise fail(schema.describe(), value)
        out = {}
        for k, v in value.items():
            if schema.keys and k not in schema.keys:
                raise ProfileError(f"{fname}: unknown key '{key}.{k}'; allowed here: {list(schema.keys)}")
            out[str(k)] = _validate(schema.value, v, f"{key}.{k}", fname)
        return Section(out)
    try:
        return schema.check(value)
    except (TypeError, ValueError) as exc:
        raise fail(str(exc), value) from None
