"""The VehicleDriveline C FMU's interface: its variables (start values from `models/driveline.toml`)
and its constants (torque map, gear ratios, and the diaphragm spring of `models/actuator.toml`).

The model itself is `c_fmus/VehicleDriveline/driveline.c`; it holds no number of its own. The loader
checks every entry's unit and sign and the tables' shape, with one-line errors naming the file and
entry; the C model checks the parameters again when a host has changed them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..datafile import entry, entry_list, models_dir, read_toml, reject_unknown, section
from ..errors import ParameterError
from ..fmi_export.variables import Variable
from ..plant.parameters import load_actuator
from ..plant.spring import SpringLoad

N_GEARS = 5  # the interface: gear 0 = neutral, 1..5

# (table, key in the file, FMU parameter name, unit, sign rule, description)
SCALARS: tuple[tuple[str, str, str, str, str, str], ...] = (
    ("engine", "inertia", "engine_inertia", "kg.m2", "positive", "engine inertia J_e (crank, flywheel)"),
    ("engine", "idle_speed", "idle_speed", "rad/s", "positive", "idle speed, the governor's set point"),
    ("engine", "stall_speed", "stall_speed", "rad/s", "positive",
     "below this speed the engine stalls (latched for the rest of the run)"),
    ("engine", "drag_torque", "engine_drag_torque", "N.m", "nonnegative",
     "closed-throttle drag, constant part: T_drag = -(drag_torque + drag_coefficient w)"),
    ("engine", "drag_coefficient", "engine_drag_coefficient", "N.m.s/rad", "nonnegative",
     "closed-throttle drag, speed-proportional part"),
    ("governor", "proportional_gain", "governor_proportional_gain", "1", "nonnegative",
     "idle governor: throttle per relative speed error (idle - w)/idle"),
    ("governor", "integral_gain", "governor_integral_gain", "1/s", "nonnegative",
     "idle governor: integral gain on the relative speed error"),
    ("clutch", "friction_coefficient", "clutch_friction_coefficient", "1", "positive",
     "dynamic friction coefficient mu of the facings"),
    ("clutch", "static_friction_coefficient", "clutch_static_friction_coefficient", "1", "positive",
     "static friction coefficient mu_s >= mu: a locked clutch holds up to 2 mu_s r F"),
    ("clutch", "mean_radius", "clutch_mean_radius", "m", "positive", "mean friction radius r"),
    ("clutch", "clamp_force", "clutch_clamp_force", "N", "positive",
     "engaged clamp force F0 (at positions <= the spring's contact point x0)"),
    ("clutch", "kiss_point", "kiss_point", "m", "positive",
     "release-bearing position where the clamp force reaches 0 (must be > x0)"),
    ("clutch", "input_inertia", "input_inertia", "kg.m2", "positive",
     "clutch disc, gearbox input shaft and gears, referred to the input"),
    ("gearbox", "efficiency", "gearbox_efficiency", "1", "positive", "gearbox efficiency (0, 1]"),
    ("gearbox", "final_drive_ratio", "final_drive_ratio", "1", "positive", "final drive ratio"),
    ("gearbox", "final_drive_efficiency", "final_drive_efficiency", "1", "positive",
     "final drive efficiency (0, 1]"),
    ("vehicle", "mass", "vehicle_mass", "kg", "positive", "vehicle mass"),
    ("vehicle", "wheel_radius", "wheel_radius", "m", "positive", "wheel rolling radius"),
    ("vehicle", "wheel_inertia", "wheel_inertia", "kg.m2", "nonnegative",
     "all wheels, tyres, discs and half shafts"),
    ("vehicle", "rolling_resistance", "rolling_resistance", "1", "nonnegative",
     "rolling resistance coefficient c_r"),
    ("vehicle", "rolling_speed_scale", "rolling_speed_scale", "m/s", "positive",
     "v_eps of the rolling resistance c_r m g cos(grade) tanh(v/v_eps)"),
    ("vehicle", "drag_area", "drag_area", "m2", "nonnegative", "aerodynamic c_d A"),
    ("vehicle", "air_density", "air_density", "kg/m3", "nonnegative", "air density"),
    ("vehicle", "grade", "road_grade", "rad", "any", "road grade angle, positive uphill"),
    ("vehicle", "gravity", "gravity", "m/s2", "positive", "gravitational acceleration"),
    ("initial", "vehicle_speed", "vehicle_speed_start", "m/s", "any", "initial vehicle speed"),
    ("solver", "internal_step", "internal_step", "s", "positive",
     "largest internal RK4 substep (each communication step is split into equal substeps)"),
)
# tables: (table, key, unit, sign rule)
TABLES: tuple[tuple[str, str, str, str], ...] = (
    ("engine", "torque_map_speed", "rad/s", "nonnegative"),
    ("engine", "torque_map_torque", "N.m", "nonnegative"),
    ("gearbox", "ratios", "1", "positive"),
)


@dataclass(frozen=True)
class DrivelineData:
    """The checked contents of driveline.toml: FMU parameter name -> SI value, and the tables."""

    values: dict[str, float]
    torque_map_speed: tuple[float, ...]
    torque_map_torque: tuple[float, ...]
    gear_ratios: tuple[float, ...]


def load_driveline(path: str | Path | None = None) -> DrivelineData:
    """Load and check a driveline data file (default: the shipped `driveline.toml`)."""
    path = Path(path) if path is not None else models_dir() / "driveline.toml"
    data = read_toml(path)
    names = sorted({name for name, *_ in SCALARS} | {name for name, *_ in TABLES})
    reject_unknown(data, set(names), str(path))
    values: dict[str, float] = {}
    tables: dict[str, tuple[float, ...]] = {}
    for name in names:
        where = f"{path}: [{name}]"
        table = section(data, name, path)
        known = {key for t, key, *_ in SCALARS if t == name} | {key for t, key, *_ in TABLES if t == name}
        reject_unknown(table, known, where)
        for t, key, fmu_name, unit, rule, _ in SCALARS:
            if t == name:
                values[fmu_name] = entry(table, key, unit, where, rule=rule)
        for t, key, unit, rule in TABLES:
            if t == name:
                tables[key] = entry_list(table, key, unit, where, rule)
    speed, torque = tables["torque_map_speed"], tables["torque_map_torque"]
    where = f"{path}: [engine]"
    if len(speed) < 2 or len(speed) != len(torque):
        raise ParameterError(f"{where} torque_map_speed and torque_map_torque need the same length >= 2, "
                             f"got {len(speed)} and {len(torque)}")
    if any(b <= a for a, b in zip(speed, speed[1:], strict=False)):
        raise ParameterError(f"{where} torque_map_speed must increase strictly")
    if len(tables["ratios"]) != N_GEARS:
        raise ParameterError(f"{path}: [gearbox] ratios: need {N_GEARS} gears, got {len(tables['ratios'])}")
    return DrivelineData(values, speed, torque, tables["ratios"])


def spring() -> SpringLoad:
    """The diaphragm spring of the actuator data: Fs(x) on the release bearing, contact point x0."""
    return SpringLoad.from_parameters(load_actuator())


def driveline_constants() -> dict:
    """The C model's tables and the spring polynomial (model_variables.h)."""
    data, s = load_driveline(), spring()
    return {
        "TORQUE_MAP_SPEED": list(data.torque_map_speed),    # rad/s
        "TORQUE_MAP_TORQUE": list(data.torque_map_torque),  # N.m, full load
        "GEAR_RATIOS": list(data.gear_ratios),              # gears 1..N_GEARS
        "SPRING_C0": s.c0, "SPRING_C1": s.c1, "SPRING_C2": s.c2, "SPRING_C3": s.c3,  # N, N/m, N/m2, N/m3
        "SPRING_X0": s.x0,                                   # m, contact point
    }


# the display units of the parameters where people read them (FMI displayUnit; values stay SI)
DISPLAY = {"idle_speed": "rpm", "stall_speed": "rpm", "vehicle_speed_start": "km/h", "kiss_point": "mm"}
MECHANICAL = ("engine_inertia", "input_inertia", "vehicle_mass", "wheel_radius", "wheel_inertia",
              "final_drive_ratio")
CLUTCH = ("clutch_friction_coefficient", "clutch_mean_radius", "clutch_clamp_force", "kiss_point")


def driveline_variables() -> list[Variable]:
    """Inputs, outputs and parameters of VehicleDriveline, in value-reference order."""
    data = load_driveline()
    position, gear = "clutch_position_mm", "gear"
    # direct feedthrough in step mode (the outputs are functions of the state and the inputs now): the
    # position sets the capacity and the spring force; throttle and capacity decide whether a locked
    # clutch holds and what torque it carries; a new gear synchronizes the input shaft with the wheels
    torque_inputs = (position, "throttle", gear)
    variables = [
        Variable(position, "input", "release-bearing position: 0 = engaged, grows when releasing "
                 "(the actuator's x1, in mm)", "mm", start=0.0),
        Variable("throttle", "input", "accelerator pedal: throttle 0..1", "1", start=0.0, min=0.0, max=1.0),
        Variable(gear, "input", "gear: 0 = neutral, 1..5", None, type="Integer", start=0, min=0,
                 max=len(data.gear_ratios)),
        Variable("engine_speed", "output", "engine speed", "rad/s", display_unit="rpm", depends=(),
                 initial_depends=("engine_speed_start",)),
        Variable("vehicle_speed", "output", "vehicle speed", "m/s", display_unit="km/h", depends=(gear,),
                 initial_depends=("vehicle_speed_start",)),
        Variable("clutch_slip_speed", "output", "engine speed minus gearbox input shaft speed", "rad/s",
                 display_unit="rpm", depends=(gear,),
                 initial_depends=("engine_speed_start", "vehicle_speed_start", gear, "final_drive_ratio",
                                  "wheel_radius")),
        Variable("clutch_torque", "output", "transmitted clutch torque, positive engine to wheels", "N.m",
                 depends=torque_inputs, initial_depends=None),
        Variable("clutch_capacity", "output", "dynamic clutch torque capacity 2 mu r F_clamp(x)", "N.m",
                 depends=(position,), initial_depends=(position, *CLUTCH)),
        Variable("release_force", "output", "diaphragm spring force on the release bearing Fs(x), "
                 "positive towards smaller positions (the actuator's load_force)", "N",
                 depends=(position,), initial_depends=(position,)),
        Variable("clutch_locked", "output", "clutch stuck (no slip)", None, type="Boolean",
                 depends=torque_inputs, initial_depends=None),
        Variable("engine_stalled", "output", "engine stalled (latched)", None, type="Boolean", depends=(),
                 initial_depends=("engine_speed_start", "stall_speed")),
        Variable("engine_work", "output", "integral of engine torque x engine speed (net of drag)", "J",
                 depends=(), initial_depends=()),
        Variable("clutch_heat", "output", "integral of |clutch torque x slip speed|", "J", depends=(),
                 initial_depends=()),
        Variable("driveline_loss", "output", "gearbox and final drive efficiency losses, and the "
                 "synchronization losses of gear changes", "J", depends=(gear,), initial_depends=()),
        Variable("resistance_work", "output", "work of rolling, aerodynamic and grade resistance", "J",
                 depends=(), initial_depends=()),
        Variable("kinetic_energy", "output", "engine, input shaft, wheels and vehicle", "J",
                 depends=(gear,), initial_depends=("engine_speed_start", "vehicle_speed_start", gear,
                                                   *MECHANICAL)),
        Variable("engine_speed_start", "parameter", "initial engine speed (below stall_speed: the engine "
                 "is off)", "rad/s", start=data.values["idle_speed"], display_unit="rpm"),
    ]
    variables += [Variable(name, "parameter", description, unit, start=data.values[name],
                           display_unit=DISPLAY.get(name))
                  for _, _, name, unit, _, description in SCALARS]
    return variables
