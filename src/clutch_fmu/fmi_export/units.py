"""SI units used by the FMUs, as FMI 2.0 BaseUnit exponents (kg, m, s, A, K, mol, cd, rad).

Names follow the FMI/Modelica convention ("N.m", "kg.m2"). Display units (mm for positions) are
for people; values cross the FMI boundary in the base unit.
"""

from __future__ import annotations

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

DISPLAY_UNITS: dict[str, tuple[tuple[str, float], ...]] = {
    "m": (("mm", 1000.0),),
    "m/s": (("mm/s", 1000.0),),
}
"""Per unit: (display unit name, factor) with display value = factor * value."""
