"""Typed, frozen parameter sets: one per density, defaults written once, one validation.

A density's parameters are a frozen dataclass deriving from :class:`ParameterSet`; each field
is declared with :func:`param` (its default, unit, meaning and bounds). Making one, or
:meth:`ParameterSet.replace`-ing a value, checks every value in one place: unknown names,
non-numbers, NaN, infinities and values outside the bounds are refused with a ``ValueError``
that names the parameter and the density.

>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Noise(ParameterSet):
...     sigma: float = param(0.1, unit="m", doc="noise std", low=0.0)
>>> Noise().sigma
0.1
>>> Noise().replace(sigma=0.3)
Noise(sigma=0.3)
>>> Noise(sigma=float("nan"))
Traceback (most recent call last):
...
ValueError: Noise parameter sigma must be a finite number, positive; got nan (noise std, m)
>>> Noise().replace(sigmaa=1.0)
Traceback (most recent call last):
...
ValueError: Noise has no parameter 'sigmaa'; its parameters: sigma
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["ParameterSet", "param", "FreeParameters", "as_parameter_set"]


def param(default: Any, unit: str = "1", doc: str = "", low: float | None = None, inclusive: bool = False,
          high: float | None = None) -> Any:
    """A field of a :class:`ParameterSet`: ``default`` (a number, or a tuple of numbers for one per
    component), its unit and meaning, and the bounds every value must respect (``low`` exclusive
    unless ``inclusive``; ``high`` inclusive)."""
    meta = {"unit": unit, "doc": doc, "low": low, "inclusive": inclusive, "high": high}
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return dataclasses.field(default_factory=lambda: value, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class ParameterSet:
    """Base of the parameter sets; subclasses are frozen dataclasses whose fields use :func:`param`."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):
                value = tuple(value)
                object.__setattr__(self, f.name, value)
            if f.metadata.get("numeric", True) is False:
                continue
            object.__setattr__(self, f.name, type(self).checked(f.name, value))

    @classmethod
    def checked(cls, name: str, value: Any) -> Any:
        """``value`` checked against parameter ``name``'s rule (as floats), or ``ValueError`` naming
        it; the one validation, used without making a set too (e.g. a density that also holds a
        network)."""
        f = {f.name: f for f in dataclasses.fields(cls)}[name]
        meta = f.metadata
        if isinstance(value, list):
            value = tuple(value)
        values = value if isinstance(value, tuple) else (value,)
        low, high, inclusive = meta.get("low"), meta.get("high"), meta.get("inclusive", False)
        ok = bool(values) and all(_is_number(v) for v in values)
        if ok and low is not None:
            ok = all(v >= low if inclusive else v > low for v in values)
        if ok and high is not None:
            ok = all(v <= high for v in values)
        if not ok:
            raise ValueError(f"{cls.__name__} parameter {name} must be {cls._rule(meta)}; got {value!r}{cls._about(meta)}")
        if isinstance(value, tuple):
            return tuple(float(v) for v in value)
        return float(value) if isinstance(value, int) and not isinstance(value, bool) else value

    @classmethod
    def default(cls, name: str) -> Any:
        """Parameter ``name``'s default."""
        f = {f.name: f for f in dataclasses.fields(cls)}[name]
        return f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]

    @staticmethod
    def _rule(meta: Mapping[str, Any]) -> str:
        low, high, inclusive = meta.get("low"), meta.get("high"), meta.get("inclusive", False)
        parts = []
        if low is not None:
            parts.append("positive" if low == 0 and not inclusive else f"{'at least' if inclusive else 'above'} {low:g}")
        if high is not None:
            parts.append(f"at most {high:g}")
        return "a finite number" + (", " + " and ".join(parts) if parts else "")

    @staticmethod
    def _about(meta: Mapping[str, Any]) -> str:
        doc, unit = meta.get("doc", ""), meta.get("unit", "1")
        if not doc:
            return ""
        return f" ({doc}, {unit})" if unit != "1" else f" ({doc})"

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameters' names, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **overrides: Any) -> ParameterSet:
        """A copy with ``overrides`` (checked like a new set; an unknown name is refused)."""
        unknown = set(overrides) - set(self.names())
        if unknown:
            raise ValueError(f"{type(self).__name__} has no parameter {', '.join(repr(u) for u in sorted(unknown))}; "
                             f"its parameters: {', '.join(self.names()) or 'none'}")
        return dataclasses.replace(self, **overrides)

    def as_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.names()}

    @classmethod
    def catalogue(cls) -> list[dict[str, Any]]:
        """One row per parameter: name, default, unit, meaning, bounds (for the docs and the CLI)."""
        rows = []
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
            rows.append({"name": f.name, "default": default, "unit": f.metadata.get("unit", "1"),
                         "doc": f.metadata.get("doc", ""), "rule": cls._rule(f.metadata)})
        return rows


class FreeParameters(ParameterSet):
    """An ad-hoc parameter set from a mapping (``density(..., params={"sigma": 0.1})``): every value
    a finite number or a tuple of them; attribute access; frozen.

    >>> p = FreeParameters({"sigma": 0.1, "phi": 0.9})
    >>> p.sigma, p.replace(phi=0.5).phi
    (0.1, 0.5)
    """

    def __init__(self, values: Mapping[str, Any] | None = None) -> None:
        values = dict(values or {})
        for name, value in values.items():
            if not isinstance(name, str) or not name.isidentifier():
                raise ValueError(f"parameter names are identifiers, got {name!r}")
            vals = tuple(value) if isinstance(value, (list, tuple)) else (value,)
            if not vals or not all(_is_number(v) for v in vals):
                raise ValueError(f"parameter {name} must be a finite number (or a tuple of them); got {value!r}")
            values[name] = tuple(float(v) for v in vals) if isinstance(value, (list, tuple)) else float(value)
        object.__setattr__(self, "_values", values)

    def __getattr__(self, name: str) -> Any:
        values = object.__getattribute__(self, "_values")
        if name in values:
            return values[name]
        raise AttributeError(f"no parameter {name!r}; the parameters: {', '.join(values) or 'none'}")

    def __setattr__(self, name: str, value: Any) -> None:
        raise dataclasses.FrozenInstanceError(f"parameters are frozen; use .replace({name}=...)")

    def names(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(self._values)

    def replace(self, **overrides: Any) -> FreeParameters:
        unknown = set(overrides) - set(self._values)
        if unknown:
            raise ValueError(f"no parameter {', '.join(repr(u) for u in sorted(unknown))}; the parameters: "
                             f"{', '.join(self._values) or 'none'}")
        return FreeParameters({**self._values, **overrides})

    def as_dict(self) -> dict[str, Any]:
        return dict(self._values)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FreeParameters) and other._values == self._values

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._values.items())))

    def __repr__(self) -> str:
        return "FreeParameters(" + ", ".join(f"{k}={v!r}" for k, v in self._values.items()) + ")"


def as_parameter_set(params: ParameterSet | Mapping[str, Any] | None) -> ParameterSet:
    """``params`` as a parameter set: a :class:`ParameterSet` as it is, a mapping as :class:`FreeParameters`."""
    if params is None:
        return FreeParameters()
    if isinstance(params, ParameterSet):
        return params
    if isinstance(params, Mapping):
        return FreeParameters(params)
    raise ValueError(f"params must be a ParameterSet or a mapping of name to number, got {type(params).__name__}")
