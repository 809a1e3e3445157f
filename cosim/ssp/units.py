"""Units by their SI base-unit exponents, factor and offset (FMI 2.0 BaseUnit / SSP ssc:Unit), and
conversion between two units of the same base: value_SI = factor * value + offset."""

from __future__ import annotations

from dataclasses import dataclass

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    @classmethod
    def from_attributes(cls, name: str, attributes) -> Unit:
        """From an object or mapping with kg, m, ... factor, offset (fmpy BaseUnit, SSP BaseUnit attrib)."""
        get = attributes.get if isinstance(attributes, dict) else (lambda k, d: getattr(attributes, k, d))
        return cls(
            name,
            tuple(int(get(k, 0) or 0) for k in BASE),
            float(get("factor", 1.0) or 1.0),
            float(get("offset", 0.0) or 0.0),
        )

    def describe(self) -> str:
        dims = ".".join(f"{k}{e if e != 1 else ''}" for k, e in zip(BASE, self.exponents, strict=True) if e)
        return f"{self.name} [{dims or '1'}{'' if self.factor == 1.0 else f' x{self.factor:g}'}]"


class UnitError(ValueError):
    """Two units cannot be converted into each other (message says why)."""


def conversion(
    source: Unit | None, target: Unit | None, source_name: str = "", target_name: str = ""
) -> tuple[float, float]:
    """(scale, offset) with target_value = scale * source_value + offset.

    Unknown units (no definition) convert only to a unit of the same name; no unit on either side
    converts to anything (nothing to check).
    """
    if source is None or target is None:
        if source_name and target_name and source_name != target_name:
            raise UnitError(f"unit '{source_name}' cannot be converted to '{target_name}' (no definition)")
        return 1.0, 0.0
    if source.exponents != target.exponents:
        raise UnitError(f"unit {source.describe()} cannot be converted to {target.describe()}")
    scale = source.factor / target.factor
    return scale, (source.offset - target.offset) / target.factor
