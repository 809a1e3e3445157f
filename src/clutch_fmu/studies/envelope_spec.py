"""The `[envelope]` table of a requirements file (models/requirements/robustness.toml): a box of plant
parameters whose corners and a seeded Monte Carlo are the cases `clutch-fmu verify` checks.

    [envelope]
    battery = "unknown"      # the controller is not given the battery voltage ("measured": it is)
    resistance = "unknown"   # the controller estimates the armature resistance ("model", default: its own)
    corners = true           # every corner of the box: 2^n cases for n parameters
    samples = 200            # Monte Carlo cases, uniform in the box (0: none)
    seed = 2019              # integer >= 0, required when samples > 0
    loop = "all-c"           # "all-c" (models/systems/clutch_loop_c.ssd, fast) or "python"

    [envelope.parameters.mass]   # a sweep parameter (sweep_spec.PARAMETERS) in its unit there
    unit = "%"
    low = -20
    high = 20

The cases reuse the sweep's expansion (`sweep_spec.SweepSpec.points`): the corners are the grid of
(low, high) per parameter in the canonical order of PARAMETERS, the last varying fastest; the samples
draw each parameter from its own stream, `default_rng(SeedSequence(seed, spawn_key=(k,)))`, k its
position in PARAMETERS: the same seed gives the same samples bit for bit, and adding a parameter
leaves the others' draws as they were.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..datafile import check_number
from ..errors import ParameterError
from .mismatch import Mismatch
from .sweep_spec import PARAMETERS, Distribution, SweepSpec, mismatch_of

_KEYS = {"battery", "resistance", "corners", "samples", "seed", "loop", "parameters"}
_PARAMETER_KEYS = {"unit", "low", "high"}
LOOPS = ("all-c", "python")
CORNER, SAMPLE = "corner", "sample"


@dataclass(frozen=True)
class Case:
    """One plant of the envelope: a corner or a Monte Carlo sample (`index` from 0 within its kind),
    its parameter values {name: SI} and the plant mismatch they make."""

    kind: str
    index: int
    point: dict[str, float]
    mismatch: Mismatch

    @property
    def label(self) -> str:
        """`corner 3 (mass -20%, ..., vbat 16 V (unknown))`."""
        return f"{self.kind} {self.index} ({self.mismatch.label()})"


@dataclass(frozen=True)
class Envelope:
    """A checked [envelope] table, bounds in SI: {parameter: (low, high)} in PARAMETERS order."""

    bounds: dict[str, tuple[float, float]]
    battery_measured: bool
    corners: bool
    samples: int
    seed: int | None
    all_c: bool
    resistance_estimated: bool = False  # `resistance = "unknown"`: the controller estimates R (supply.py)

    def _spec(self, kind: str) -> SweepSpec:
        grid = {p: b for p, b in self.bounds.items()} if kind == "grid" else {}
        distributions = ({p: Distribution("uniform", *b) for p, b in self.bounds.items()}
                         if kind == "monte-carlo" else {})
        return SweepSpec(Path("envelope"), "envelope", "", kind, (), (), self.battery_measured, False,
                         self.seed, self.samples, grid, distributions)

    def corner_points(self) -> list[dict[str, float]]:
        """The 2^n corners {parameter: SI}, the last parameter varying fastest; none if not `corners`."""
        return self._spec("grid").points() if self.corners else []

    def sample_points(self) -> list[dict[str, float]]:
        """The `samples` Monte Carlo points, uniform in the box, seeded (module docstring)."""
        return self._spec("monte-carlo").points() if self.samples else []

    def cases(self) -> list[Case]:
        """The corners, then the samples."""
        out = [Case(CORNER, i, p, self._mismatch(p)) for i, p in enumerate(self.corner_points())]
        out += [Case(SAMPLE, i, p, self._mismatch(p)) for i, p in enumerate(self.sample_points())]
        return out

    def _mismatch(self, point: dict[str, float]) -> Mismatch:
        mismatch = mismatch_of(point, self.battery_measured)
        return replace(mismatch, resistance_estimated=self.resistance_estimated)

    def describe(self) -> str:
        """`mass -20..20 %, ..., battery_voltage 9..16 V (unknown)`."""
        parts = []
        for p, (low, high) in self.bounds.items():
            info = PARAMETERS[p]
            unit = "" if info.unit == "1" else f" {info.unit}"
            parts.append(f"{p} {low / info.to_si:g}..{high / info.to_si:g}{unit}")
        return ", ".join(parts) + f"; battery {'measured' if self.battery_measured else 'unknown'}"


def load_envelope(path: Path, table: Any) -> Envelope:
    """Check the [envelope] table of the requirements file `path`; one-line errors name the key."""
    where = f"{path}: [envelope]"
    if not isinstance(table, dict):
        raise ParameterError(f"{where} must be a table (battery, corners, samples, seed, parameters)")
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise ParameterError(f"{where} {unknown[0]}: unknown key; valid: {', '.join(sorted(_KEYS))}")
    battery = table.get("battery", "measured")
    if battery not in ("measured", "unknown"):
        raise ParameterError(f"{where} battery: must be 'measured' or 'unknown', got {battery!r}")
    resistance = table.get("resistance", "model")
    if resistance not in ("model", "unknown"):
        raise ParameterError(f"{where} resistance: must be 'model' or 'unknown', got {resistance!r}")
    corners = table.get("corners", True)
    if not isinstance(corners, bool):
        raise ParameterError(f"{where} corners: must be true or false, got {corners!r}")
    samples = table.get("samples", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise ParameterError(f"{where} samples: must be an integer >= 0, got {samples!r}")
    seed = table.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ParameterError(f"{where} seed: must be an integer >= 0, got {seed!r}")
    if samples and seed is None:
        raise ParameterError(f"{where}: missing key 'seed' (an integer >= 0; samples = {samples} needs it)")
    loop = table.get("loop", "all-c")
    if loop not in LOOPS:
        raise ParameterError(f"{where} loop: must be one of {', '.join(LOOPS)}, got {loop!r}")
    if not corners and not samples:
        raise ParameterError(f"{where}: no cases (corners = false and samples = 0)")
    parameters = table.get("parameters")
    if not isinstance(parameters, dict) or not parameters:
        raise ParameterError(f"{where}: needs [envelope.parameters.NAME] tables (unit, low, high); names: "
                             f"{', '.join(PARAMETERS)}")
    bounds = {}
    for name, item in parameters.items():
        bounds[name] = _bounds(path, name, item)
    ordered = {p: bounds[p] for p in PARAMETERS if p in bounds}
    return Envelope(ordered, battery == "measured", corners, samples, seed, loop == "all-c",
                    resistance == "unknown")


def _bounds(path: Path, name: str, item: Any) -> tuple[float, float]:
    where = f"{path}: [envelope.parameters.{name}]"
    info = PARAMETERS.get(name)
    if info is None:
        raise ParameterError(f"{where}: unknown parameter; choose from {', '.join(PARAMETERS)}")
    if not isinstance(item, dict):
        raise ParameterError(f"{where} must be a table (unit, low, high)")
    unknown = sorted(set(item) - _PARAMETER_KEYS)
    if unknown:
        raise ParameterError(f"{where} {unknown[0]}: unknown key; valid: unit, low, high")
    for key in ("unit", "low", "high"):
        if key not in item:
            raise ParameterError(f"{where}: missing key '{key}'")
    if item["unit"] != info.unit:
        raise ParameterError(f"{where} unit: must be '{info.unit}', got {item['unit']!r}")
    values = [check_number(item[key], "any", f"{where} {key}", info.unit) * info.to_si
              for key in ("low", "high")]
    if not values[0] < values[1]:
        raise ParameterError(f"{where} high: must be > low = {item['low']:g} {info.unit}, "
                             f"got {item['high']:g}")
    return values[0], values[1]
