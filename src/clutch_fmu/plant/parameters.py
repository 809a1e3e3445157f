"""Plant parameters as data: the schema, the loader of `models/actuator.toml` and its validation.

Every value is SI. The file gives each key a `value`, a `unit` (checked against the schema) and a
`source`; `voltage_map` names the CSV table of va(x3) beside it. The same validation serves the file
loader and an FMU whose parameters a host has changed, so both fail with the same clear message.

The armature resistance R (`armature_resistance`) is a parameter beside the table: the plant's map is
va_table(x3) + (R - R_table) x3 with R_table the table's own resistance (`voltage_map.py` says why the
brush drop stays); `spring_scale` multiplies Fs(x1) with the contact point x0 unchanged (`spring.py`).
Both are 1:1 at their shipped values, so the nominal plant is the table's and the polynomial's.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

from ..datafile import models_dir, read_toml, reject_unknown
from ..errors import ParameterError
from .voltage_map import VoltageMap, load_voltage_map


@dataclass(frozen=True)
class ParameterSpec:
    """One plant parameter: its key, SI unit, the paper's symbol, sign rule and meaning."""

    key: str
    unit: str
    symbol: str
    rule: str  # "positive", "nonnegative" or "any"
    description: str


PLANT_SCHEMA: tuple[ParameterSpec, ...] = (
    ParameterSpec("battery_voltage", "V", "vbat", "positive", "supply voltage of the PWM bridge"),
    ParameterSpec("inductance", "H", "La", "positive", "armature inductance"),
    ParameterSpec("torque_constant", "N.m/A", "Kt", "positive", "motor torque constant"),
    ParameterSpec("back_emf_constant", "V.s/rad", "Kv", "positive", "motor back-EMF constant"),
    ParameterSpec("rotor_inertia", "kg.m2", "Jm", "nonnegative", "rotor and screw inertia"),
    ParameterSpec("motor_friction_torque", "N.m", "Tmf", "nonnegative", "motor Coulomb friction torque"),
    ParameterSpec("mass", "kg", "m", "positive", "translating mass: nut, rod, bearing, lever"),
    ParameterSpec("screw_lead", "m", "h", "positive", "ball-screw lead (travel per motor revolution)"),
    ParameterSpec("coulomb_friction", "N", "Ff0(0)", "nonnegative", "Coulomb friction at the nut"),
    ParameterSpec("viscous_friction", "N.s/m", "dFf/dx2", "nonnegative", "viscous friction coefficient"),
    ParameterSpec("load_friction_slope", "N/m", "dFf/dx1", "nonnegative",
                  "friction increase per metre of spring deflection beyond x0"),
    ParameterSpec("spring_c0", "N", "Fs c0", "any", "spring load polynomial, constant term"),
    ParameterSpec("spring_c1", "N/m", "Fs c1", "any", "spring load polynomial, linear coefficient"),
    ParameterSpec("spring_c2", "N/m2", "Fs c2", "any", "spring load polynomial, quadratic coefficient"),
    ParameterSpec("spring_c3", "N/m3", "Fs c3", "any", "spring load polynomial, cubic coefficient"),
    ParameterSpec("friction_velocity_scale", "m/s", "v_eps", "positive",
                  "stick speed scale of the regularized friction: stick damping Fc/v_eps"),
    # every plant parameter a parameter (issue 19 item 3)
    ParameterSpec("armature_resistance", "Ohm", "R", "positive",
                  "armature resistance: va(x3) = va_table(x3) + (R - R_table) x3"),
    ParameterSpec("spring_scale", "1", "Fs scale", "positive",
                  "factor on the spring load Fs(x1), its contact point x0 unchanged"),
    # end stops (issue 19 item 1)
    ParameterSpec("stop_lower_position", "m", "x_min", "any", "lower end stop: the travel's engaged end"),
    ParameterSpec("stop_upper_position", "m", "x_max", "any", "upper end stop: the travel's released end"),
    ParameterSpec("stop_restitution", "1", "e", "nonnegative",
                  "restitution coefficient of an end-stop impact, v+ = -e v- (0 inelastic ... 1 elastic)"),
    ParameterSpec("stop_rest_speed", "m/s", "v_rest", "nonnegative",
                  "impact speed below which an end-stop impact is inelastic (ends repeated tiny bounces)"),
)
PLANT_KEYS = tuple(spec.key for spec in PLANT_SCHEMA)


@dataclass(frozen=True)
class ActuatorParameters:
    """Validated plant parameters (SI) and the va(x3) map of the winding (at `armature_resistance`)."""

    battery_voltage: float
    inductance: float
    torque_constant: float
    back_emf_constant: float
    rotor_inertia: float
    motor_friction_torque: float
    mass: float
    screw_lead: float
    coulomb_friction: float
    viscous_friction: float
    load_friction_slope: float
    spring_c0: float
    spring_c1: float
    spring_c2: float
    spring_c3: float
    friction_velocity_scale: float
    # every plant parameter a parameter (issue 19 item 3)
    armature_resistance: float
    spring_scale: float
    voltage_map: VoltageMap  # the winding's va(x3) at armature_resistance (the table shifted, voltage_map.py)
    # end stops (issue 19 item 1)
    stop_lower_position: float
    stop_upper_position: float
    stop_restitution: float
    stop_rest_speed: float
    voltage_map: VoltageMap

    def values(self) -> dict[str, float]:
        """The scalar parameters by key (the voltage map left out)."""
        return {name: getattr(self, name) for name in _SCALARS}

    def replace(self, origin: str = "parameters", **changes: float) -> ActuatorParameters:
        """A validated copy with some scalar values changed."""
        values = self.values()
        unknown = sorted(set(changes) - set(values))
        if unknown:
            raise ParameterError(f"{origin}: unknown parameter(s) {', '.join(unknown)}")
        values.update(changes)
        return from_values(values, self.voltage_map, origin)


_SCALARS = tuple(f.name for f in fields(ActuatorParameters) if f.name != "voltage_map")  # `values`' keys


def check_value(key: str, value: object, origin: str) -> float:
    """Check one scalar against the schema; return it as float or raise ParameterError."""
    spec = _SPEC_BY_KEY.get(key)
    if spec is None:
        raise ParameterError(f"{origin}: unknown parameter '{key}'")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{origin}: [{key}] value must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{origin}: [{key}] value must be finite, got {value}")
    if spec.rule == "positive" and not value > 0.0:
        raise ParameterError(f"{origin}: [{key}] must be > 0 {spec.unit}, got {value}")
    if spec.rule == "nonnegative" and not value >= 0.0:
        raise ParameterError(f"{origin}: [{key}] must be >= 0 {spec.unit}, got {value}")
    return value


def from_values(values: Mapping[str, float], voltage_map: VoltageMap, origin: str) -> ActuatorParameters:
    """Validate a complete mapping key -> SI value and build the parameters; `voltage_map` (a table, or
    another parameter set's map) is shifted to the armature resistance of `values`."""
    missing = [key for key in PLANT_KEYS if key not in values]
    if missing:
        raise ParameterError(f"{origin}: missing parameter(s) {', '.join(missing)}")
    checked = {key: check_value(key, values[key], origin) for key in PLANT_KEYS}
    winding = voltage_map.with_resistance(checked["armature_resistance"], origin)
    params = ActuatorParameters(voltage_map=winding, **checked)
    _check_stops(params, origin)
    _check_spring(params, origin)
    return params


def _file_key(path: Path) -> tuple | None:
    """What identifies a file and its content: (resolved path, SHA-256 of its bytes); None if unreadable.
    (Reading and hashing the two small files costs about 20 us; parsing them and building the map 5 ms.)"""
    try:
        return (str(path.resolve()), hashlib.sha256(path.read_bytes()).digest())
    except OSError:
        return None


# loaded parameter sets by their file's key, with their voltage map's path and key: a sweep loads the same
# file for every run (a third of a run's set-up); both files' bytes unchanged, the same (frozen) object
_LOADED: dict[tuple, tuple[ActuatorParameters, Path, tuple | None]] = {}


def load_actuator(path: str | Path | None = None) -> ActuatorParameters:
    """Load and validate a plant parameter file (default: the shipped `actuator.toml`); the same file
    again, its bytes and its voltage map's unchanged: the object loaded before."""
    path = Path(path) if path is not None else models_dir() / "actuator.toml"
    key = _file_key(path)
    hit = _LOADED.get(key) if key is not None else None
    if hit is not None and _file_key(hit[1]) == hit[2]:
        return hit[0]
    params, map_path = _load_actuator(path)
    if key is not None:
        _LOADED[key] = (params, map_path, _file_key(map_path))
    return params


def _load_actuator(path: Path) -> tuple[ActuatorParameters, Path]:
    """The parameter set of `path` and the path of its voltage map."""
    data = read_toml(path)
    values: dict[str, float] = {}
    for key in PLANT_KEYS:
        entry = data.get(key)
        if entry is None:
            raise ParameterError(f"{path}: missing key [{key}]")
        if not isinstance(entry, dict) or "value" not in entry or "unit" not in entry:
            raise ParameterError(f"{path}: [{key}] needs 'value' and 'unit'")
        spec = _SPEC_BY_KEY[key]
        if entry["unit"] != spec.unit:
            raise ParameterError(f"{path}: [{key}] unit must be '{spec.unit}', got '{entry['unit']}'")
        values[key] = check_value(key, entry["value"], str(path))
    reject_unknown(data, {*_SPEC_BY_KEY, "voltage_map"}, str(path))
    map_name = data.get("voltage_map")
    if not isinstance(map_name, str):
        raise ParameterError(f"{path}: 'voltage_map' must name the va(x3) table file")
    map_path = path.parent / map_name
    voltage_map = load_voltage_map(map_path)
    table = voltage_map.resistance
    if abs(values["armature_resistance"] - table) > 0.01 * table:
        warnings.warn(f"{path}: [armature_resistance] {values['armature_resistance']:g} Ohm differs from the "
                      f"resistance of {map_name} ({table:g} Ohm, its end slopes) by more than 1 %: the "
                      "table is shifted by the difference", stacklevel=3)
    return from_values(values, voltage_map, str(path)), map_path


def _check_stops(params: ActuatorParameters, origin: str) -> None:
    """The end stops must enclose a stroke; the restitution lies in [0, 1]."""
    if not params.stop_lower_position < params.stop_upper_position:
        raise ParameterError(f"{origin}: [stop_lower_position] must be below [stop_upper_position], got "
                             f"{params.stop_lower_position} >= {params.stop_upper_position} m")
    if not params.stop_restitution <= 1.0:
        raise ParameterError(f"{origin}: [stop_restitution] must be <= 1, got {params.stop_restitution}")


def _check_spring(params: ActuatorParameters, origin: str) -> None:
    """The spring polynomial must have its contact point x0 in the stroke, and its load Fs must stay
    >= 0 from x0 to the upper end stop (see `spring.py`): a spring that pulls is wrong data."""
    from .spring import SpringLoad  # local import: spring.py depends on nothing here

    try:
        spring = SpringLoad.from_parameters(params)
    except ValueError as exc:
        raise ParameterError(f"{origin}: [spring_c0..spring_c3] {exc}") from None
    upper = params.stop_upper_position
    x, fs = spring.lowest_beyond_contact(upper)
    if fs < 0.0:
        raise ParameterError(f"{origin}: [spring_c0..spring_c3] spring load Fs turns negative within the "
                             f"stroke ({fs:.4g} N at {x * 1e3:.4g} mm, upper end stop at "
                             f"{upper * 1e3:.4g} mm)")


_SPEC_BY_KEY = {spec.key: spec for spec in PLANT_SCHEMA}
