"""SI units used by the FMUs, as FMI 2.0 BaseUnit exponents (kg, m, s, A, K, mol, cd, rad).

Names follow the FMI/Modelica convention ("N.m", "kg.m2"). Display units (mm for positions) are
for people; values cross the FMI boundary in the base unit.
"""

from __future__ import annotations

import math

BASE_UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "N.s/m": {"kg": 1, "s": -1},
    "N/m": {"kg": 1, "s": -2},
    "N/m2": {"kg": 1, "m": -1, "s": -2},
    "N/m3": {"kg": 1, "m": -2, "s": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "rad/s": {"rad": 1, "s": -1},
    "1/m": {"m": -1},
    "1/(m.s)": {"m": -1, "s": -1},
    "s/m": {"m": -1, "s": 1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg/m3": {"kg": 1, "m": -3},
    "m2": {"m": 2},
    "rad": {"rad": 1},
    # scaled units, for the C FMUs that stand in for other tools (factor in UNIT_FACTORS)
    "mm": {"m": 1},
    "mm/s": {"m": 1, "s": -1},
    "%": {},
}

UNIT_FACTORS: dict[str, float] = {"mm": 1e-3, "mm/s": 1e-3, "%": 1e-2}
"""Units that are not SI: value in the base unit = factor * value (the BaseUnit `factor`)."""

DISPLAY_UNITS: dict[str, tuple[str, float, float]] = {
    "mm": ("m", 1000.0, 0.0),
    "mm/s": ("m/s", 1000.0, 0.0),
    "rpm": ("rad/s", 60.0 / (2.0 * math.pi), 0.0),
    "km/h": ("m/s", 3.6, 0.0),
}
"""Display units (FMI 2.0 DisplayUnit): name -> (its unit, factor, offset) with display value =
factor * value + offset. A variable names one as its `displayUnit`; a Unit of an FMU's
UnitDefinitions lists only the display units its variables name."""


def base_unit(name: str) -> dict[str, float]:
    """The FMI 2.0 BaseUnit of a unit name: its non-zero exponents and `factor` if not 1."""
    if name not in BASE_UNITS:
        raise ValueError(f"unit '{name}' has no BaseUnit definition in units.py")
    out: dict[str, float] = dict(BASE_UNITS[name])
    if name in UNIT_FACTORS:
        out["factor"] = UNIT_FACTORS[name]
    return out


def display_unit(name: str, unit: str) -> tuple[float, float]:
    """(factor, offset) of display unit `name` for a variable in `unit`; ValueError if it is not one."""
    if name not in DISPLAY_UNITS:
        raise ValueError(f"display unit '{name}' is not defined in units.py ({', '.join(DISPLAY_UNITS)})")
    of, factor, offset = DISPLAY_UNITS[name]
    if of != unit:
        raise ValueError(f"display unit '{name}' is for '{of}', not '{unit}'")
    return factor, offset
