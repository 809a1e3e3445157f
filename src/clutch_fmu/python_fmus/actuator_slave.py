"""The ClutchActuator FMU: `ActuatorPlant` behind FMI 2.0 co-simulation.

Inputs u [1] (clipped to [-1, 1]) and load_force [N]; outputs position [m], velocity [m/s],
current [A], spring_force [N], friction_force [N], stop_force [N] (the end stops' force, issue 19
item 1); parameters: every entry of models/actuator.toml (the end stops' positions and restitution
among them),
the initial state, the friction model (0 regularized, 1 exact stick/slip) and solver tolerances.
`do_step` integrates over any communication step with the variable-step Rodas3 solver.
"""

from __future__ import annotations

from pathlib import Path

from ..datafile import models_dir
from ..errors import ClutchFmuError
from ..fmi_export import descriptions as text
from ..fmi_export.variables import Variable, plant_parameter_variables, solver_variables
from ..plant.actuator import DEFAULT_TOLERANCES, EXACT, REGULARIZED, ActuatorPlant, SolverTolerances
from ..plant.parameters import ActuatorParameters, check_value, from_values, load_actuator
from .slave_base import INF, STEPPING, SlaveBase

FRICTION_MODEL_CODES = {0: REGULARIZED, 1: EXACT}


def actuator_variables(params: ActuatorParameters) -> list[Variable]:
    """The FMU interface; parameter start values come from the parameter file."""
    tol = DEFAULT_TOLERANCES
    values = params.values()
    spring_keys = ("spring_c0", "spring_c1", "spring_c2", "spring_c3")
    out = [
        Variable("u", "input", "PWM duty ratio, clipped to [-1, 1]; positive drives towards release",
                 "1", start=0.0, min=-1.0, max=1.0),
        Variable("load_force", "input", text.LOAD_FORCE, "N", start=0.0),
        Variable("position", "output", text.POSITION, "m", display_unit="mm", depends=(),
                 initial_depends=("position_start",)),
        Variable("velocity", "output", text.SPEED, "m/s", display_unit="mm/s", depends=(),
                 initial_depends=("velocity_start",)),
        Variable("current", "output", text.CURRENT, "A", depends=(), initial_depends=("current_start",)),
        Variable("spring_force", "output", text.SPRING_FORCE + " (0 with external_spring)",
                 "N", depends=(), initial_depends=("position_start", *spring_keys)),
        Variable("friction_force", "output", "friction force Ff, positive opposing positive speed; while "
                 "sticking the force that holds", "N", depends=("load_force",),
                 initial_depends=None),
        Variable("stop_force", "output", text.STOP_FORCE, "N", depends=("load_force",), initial_depends=None),
    ]
    out += plant_parameter_variables(values)
    out += [
        Variable("position_start", "parameter", "initial position x1(0)", "m", start=0.0, display_unit="mm"),
        Variable("velocity_start", "parameter", "initial speed x2(0)", "m/s", start=0.0, display_unit="mm/s"),
        Variable("current_start", "parameter", "initial current x3(0)", "A", start=0.0),
        Variable("friction_model", "parameter", "0 = regularized friction, a saturated stick damper "
                 "(default, fast), 1 = exact stick/slip with events (reference)", None, type="Integer",
                 start=0, min=0, max=1),
        Variable("external_spring", "parameter", "true: the diaphragm spring load Fs(x1) is left out of the "
                 "plant and arrives through load_force (a clutch or driveline model's release force)",
                 None, type="Boolean", start=False),
        *solver_variables(tol),
    ]
    return out


def _derived_output(stored: str, doc: str) -> property:
    """An output kept in `stored`, brought up to date from the plant when read or overwritten."""

    def get(self) -> float:
        self._derived()
        return getattr(self, stored)

    def put(self, value: float) -> None:
        self._derived()
        setattr(self, stored, value)

    return property(get, put, doc=doc)


class ActuatorSlave(SlaveBase):
    """pythonfmu slave of the clutch actuator plant."""

    author = "clutch-fmu"
    description = "Electric clutch actuator (DC motor, ball screw, diaphragm spring), Gao et al. 2014"

    def __init__(self, **kwargs):
        resources = kwargs.get("resources")
        data_dir = Path(resources) / "models" if resources and (Path(resources) / "models").is_dir() \
            else models_dir()
        self.nominal = load_actuator(data_dir / "actuator.toml")
        self.plant: ActuatorPlant | None = None
        super().__init__(**kwargs)

    def variables(self) -> list[Variable]:
        return actuator_variables(self.nominal)

    def check_parameter(self, name, value):
        if name in self.nominal.values():
            return check_value(name, value, self.instance_name)
        if name == "friction_model" and value not in FRICTION_MODEL_CODES:
            raise self.fail(f"friction_model must be 0 or 1, got {value}")
        if name.startswith(("rtol", "atol")) and not value > 0.0:
            raise self.fail(f"{name} must be > 0, got {value}")
        return value

    def configure(self) -> None:
        params = from_values({k: getattr(self, k) for k in self.nominal.values()},
                             self.nominal.voltage_map, self.instance_name)
        tol = SolverTolerances(self.rtol, self.atol_position, self.atol_velocity, self.atol_current)
        self.plant = ActuatorPlant(params, FRICTION_MODEL_CODES[self.friction_model], tol,
                                   external_spring=bool(self.external_spring))
        self.plant.load = self.load_force
        self.plant.reset(self.position_start, self.velocity_start, self.current_start, self.start_time)

    def refresh_outputs(self) -> None:
        plant = self.plant
        self.position, self.velocity, self.current = plant.y
        stats = plant.stats
        self.solver_steps = stats.steps
        self.rhs_evaluations = stats.rhs_evaluations
        self._derived_due = True

    # spring_force and friction_force follow the plant, computed when read: most hosts read only
    # the states, and the two cost as much as all the other outputs together
    _derived_due = False
    _spring_force = 0.0
    _friction_force = 0.0
    _stop_force = 0.0

    def _derived(self) -> None:
        if self._derived_due:
            self._spring_force = self.plant.spring_force
            self._friction_force = self.plant.friction_force
            self._stop_force = self.plant.stop_force
            self._derived_due = False

    spring_force = _derived_output("_spring_force", "Fs(x1) [N]")
    friction_force = _derived_output("_friction_force", "Ff [N], positive opposing positive speed")
    stop_force = _derived_output("_stop_force", "end stops' force [N], positive towards larger positions")

    feedthrough_inputs = frozenset({"load_force"})

    def on_input(self, name: str) -> None:
        plant = self.plant
        if plant is not None and plant.load != self.load_force:
            plant.load = self.load_force
            self._derived_due = True  # friction_force, stop_force: direct feedthrough while at rest

    def snapshot(self) -> dict:
        return self.plant.snapshot()

    def check_snapshot(self, snap) -> None:
        super().check_snapshot(snap)
        if snap["mode"] not in (-2, -1, 0, 1, 2) or snap["next_step"] < 0.0 or min(snap["stats"]) < 0:
            raise ValueError(f"model: mode {snap['mode']!r} (not -2 ... 2), next_step or stats out of range")

    def restore(self, snap: dict) -> None:
        self.plant.restore(snap)

    def advance(self, current_time: float, step_size: float) -> None:
        plant = self.plant
        model_time = plant.time if plant else 0.0
        if not (self.phase is STEPPING and 0.0 < step_size < INF  # check_step's test, inline: the hot path
                and abs(current_time - model_time) <= 1e-9 * max(1.0, abs(model_time))):
            self.check_step(current_time, step_size, model_time)  # raises with the reason
        plant.time = current_time
        try:
            plant.advance(self.u, self.load_force, step_size)
        except ClutchFmuError as exc:  # IntegrationError included
            plant.time = current_time
            raise self.fail(f"step from t = {current_time:.9g} s failed: {exc}") from None
        self.position, self.velocity, self.current = plant.y  # refresh_outputs, inline
        stats = plant.stats
        self.solver_steps = stats.steps
        self.rhs_evaluations = stats.rhs_evaluations
        self._derived_due = True
