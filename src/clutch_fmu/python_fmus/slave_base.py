"""What every clutch-fmu slave shares: variables from a `Variable` list, checked setters, the FMI
phase, and an honest FMU state (every value plus the domain object's snapshot).

Errors: bad input raises `ClutchFmuError` inside the slave; the FMI entry points here catch it, log
its message with status fmi2Error and return normally (a rejected value is not stored, a failed
step returns False). The FMU's status shim (`shim/status_shim.c`) turns that call's status into
fmi2Error. Any other exception is a bug and stays fmi2Fatal: pythonfmu then discards the instance.

Fast calls: right after pythonfmu constructs a slave (fmi2Instantiate, fmi2Reset) the shim takes
`claim_fast_calls()` from this module and from then on calls `get_real`, `set_real` and `do_step`
itself, without pythonfmu's per-call glue (the shim's docstring says why and how).
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
import weakref
from typing import Any

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from ..errors import ClutchFmuError
from ..fmi_export.variables import Variable

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
INSTANTIATED, INITIALIZING, STEPPING, TERMINATED = "instantiated", "initialization", "stepping", "terminated"
PHASES = {phase: phase for phase in (INSTANTIATED, INITIALIZING, STEPPING, TERMINATED)}
INF = math.inf  # the hot paths refuse a step size of inf (and NaN) with `0.0 < h < INF`
_constructed = threading.local()  # .slave: weak reference to the slave constructed last on this thread


def claim_fast_calls() -> tuple | None:
    """(get_real, set_real, do_step, log_queue, state_bytes_problem) of the slave constructed last on
    this thread, once; None if there is none. The status shim calls this right after pythonfmu made
    the instance, on the same thread, so it gets that instance's methods (a weak reference: never
    keeps one alive)."""
    ref = getattr(_constructed, "slave", None)
    _constructed.slave = None
    slave = ref() if ref is not None else None
    if slave is None:
        return None
    return slave.get_real, slave.set_real, slave.do_step, slave.log_queue, slave.state_bytes_problem


class SlaveBase(Fmi2Slave):
    """Base of the project's slaves. Subclasses provide `variables()`, `configure()`, `snapshot()`,
    `restore()`, `refresh_outputs()` and `advance()`; attribute names equal variable names."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _constructed.slave = weakref.ref(self)
        self.phase = INSTANTIATED
        self.start_time = 0.0
        self.interface: tuple[Variable, ...] = tuple(self.variables())
        self.by_name = {v.name: v for v in self.interface}
        self._real_names: dict[int, str] = {}
        self._real_setters: dict[int, Any] = {}
        self._plain_inputs: dict[int, str] = {}  # Real inputs with no `on_input` hook
        for v in self.interface:
            setattr(self, v.name, v.start if v.start is not None else (0.0 if v.type == "Real" else 0))
            if v.causality in ("input", "parameter"):
                setter = self._setter(v)
            else:
                setter = self._refuse_setter(v)
            variable = _TYPES[v.type](
                v.name, causality=Fmi2Causality[v.causality],
                variability=Fmi2Variability[v.resolved_variability], setter=setter)
            self.register_variable(variable, nested=False)
            if v.type == "Real":
                self._real_names[variable.value_reference] = v.name
                self._real_setters[variable.value_reference] = setter
                if v.causality == "input" and v.name not in self.feedthrough_inputs:
                    self._plain_inputs[variable.value_reference] = v.name

    # -- the hot path: pythonfmu calls these at every communication step -----------------------
    def get_real(self, vrs: list[int]) -> list[float]:
        """Values by value reference; pythonfmu's version type-checks each one (3x slower)."""
        names = self._real_names
        try:
            return [getattr(self, names[vr]) for vr in vrs]
        except KeyError as exc:
            self.report(self.fail(f"getReal: value reference {exc.args[0]} is not a Real variable"))
            return [0.0] * len(vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """Inputs without a hook and with a finite value are stored directly; everything else goes
        through its variable's setter (checks, hooks, error reports)."""
        plain, setters = self._plain_inputs, self._real_setters
        for vr, value in zip(vrs, values, strict=True):
            name = plain.get(vr)
            if name is not None and value - value == 0.0:  # finite
                setattr(self, name, value)
                continue
            setter = setters.get(vr)
            if setter is None:
                self.report(self.fail(f"setReal: value reference {vr} is not a Real variable"))
            else:
                setter(value)

    # -- to be provided by subclasses ---------------------------------------------------------
    def variables(self) -> list[Variable]:
        raise NotImplementedError

    def configure(self) -> None:
        """Build the domain objects from the current parameter values; raise ClutchFmuError if invalid."""
        raise NotImplementedError

    def refresh_outputs(self) -> None:
        raise NotImplementedError

    def snapshot(self) -> dict:
        raise NotImplementedError

    def restore(self, snap: dict) -> None:
        raise NotImplementedError

    def advance(self, current_time: float, step_size: float) -> None:
        """Integrate one communication step; raise ClutchFmuError if it cannot be taken."""
        raise NotImplementedError

    def check_parameter(self, name: str, value: Any) -> Any:
        """Check one parameter value as it is set; return the value to store. Raise a
        ClutchFmuError that names this instance (`self.fail`) if it is invalid."""
        return value

    # -- errors -------------------------------------------------------------------------------
    def fail(self, message: str) -> ClutchFmuError:
        """An error naming this instance; `raise self.fail(...)`."""
        return ClutchFmuError(f"{self.instance_name}: {message}")

    def report(self, exc: ClutchFmuError) -> None:
        """Log the error with status fmi2Error (the shim then returns fmi2Error for this call)."""
        message = str(exc)
        if not message.startswith(f"{self.instance_name}:"):
            message = f"{self.instance_name}: {message}"
        self.log(message, Fmi2Status.error)

    # -- setters ------------------------------------------------------------------------------
    def _setter(self, v: Variable):
        if v.causality == "input":
            return self._input_setter(v)
        name, is_real = v.name, v.type == "Real"

        def set_parameter(value):
            try:
                if is_real and not math.isfinite(value):
                    raise self.fail(f"{name} = {value} is not a finite number")
                if self.phase not in (INSTANTIATED, INITIALIZING):
                    raise self.fail(f"{name} is a fixed parameter: set it before or in initialization")
                setattr(self, name, self.check_parameter(name, value))
                if self.phase == INITIALIZING:
                    self._try_configure()
            except ClutchFmuError as exc:
                self.report(exc)

        return set_parameter

    def _input_setter(self, v: Variable):
        """Inputs are set at every communication step: check finiteness only, call `on_input` only
        for the inputs listed in `feedthrough_inputs` (outputs that depend on them directly)."""
        name, is_real = v.name, v.type == "Real"
        hook = self.on_input if name in self.feedthrough_inputs else None

        def set_input(value):
            if is_real and value - value != 0.0:  # NaN or infinite
                self.report(self.fail(f"{name} = {value} is not a finite number"))
                return
            setattr(self, name, value)
            if hook is not None:
                hook(name)

        return set_input

    def _refuse_setter(self, v: Variable):
        def refuse(_value):
            self.report(self.fail(f"{v.name} is an {v.causality} and cannot be set"))
        return refuse

    feedthrough_inputs: frozenset[str] = frozenset()

    def on_input(self, name: str) -> None:
        """Hook after an input named in `feedthrough_inputs` was set."""

    # -- FMI phases ---------------------------------------------------------------------------
    def _refuse_phase(self, function: str, allowed: str) -> bool:
        """True (and an fmi2Error logged) if `function` is called outside phase `allowed`: as the
        C FMUs (c_fmus/common/cfmu.c) refuse it, the state unchanged."""
        if self.phase == allowed:
            return False
        self.report(self.fail(f"{function}: not allowed in phase '{self.phase}'"))
        return True

    def setup_experiment(self, start_time: float = 0.0, *args) -> None:
        if self._refuse_phase("fmi2SetupExperiment", INSTANTIATED):
            return
        if not math.isfinite(start_time):
            self.report(self.fail(f"fmi2SetupExperiment: start time {start_time} s is not finite"))
            return
        self.start_time = float(start_time)

    def enter_initialization_mode(self, *args) -> None:
        if self._refuse_phase("fmi2EnterInitializationMode", INSTANTIATED):
            return
        self.phase = INITIALIZING
        self._try_configure()

    def exit_initialization_mode(self) -> None:
        if self._refuse_phase("fmi2ExitInitializationMode", INITIALIZING):
            return
        try:
            self.configure()  # raises with the reason if the parameters are invalid
        except ClutchFmuError as exc:
            self.report(exc)
            return
        self.refresh_outputs()
        self.phase = STEPPING

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            self.advance(current_time, step_size)
        except ClutchFmuError as exc:
            self.report(exc)
            return False
        return True

    def terminate(self) -> None:
        self.phase = TERMINATED

    def _try_configure(self) -> None:
        """Reconfigure during initialization so outputs follow parameters; errors wait for exit."""
        try:
            self.configure()
            self.refresh_outputs()
        except ClutchFmuError:
            pass

    def check_step(self, current_time: float, step_size: float, model_time: float) -> None:
        """Refuse a step out of phase, from a non-finite time, of a non-finite or non-positive size, or
        from a time the model is not at (tolerance 1e-9 s, relative beyond 1 s). Nothing changes on a
        refusal, so the check stays armed for the next call."""
        if not (self.phase is STEPPING and 0.0 < step_size < math.inf and math.isfinite(current_time)
                and abs(current_time - model_time) <= 1e-9 * max(1.0, abs(model_time))):
            if self.phase != STEPPING:
                raise self.fail(f"doStep called in phase '{self.phase}' (exit initialization mode first)")
            if not math.isfinite(current_time):
                raise self.fail(f"doStep: communication point {current_time} s is not finite")
            if not math.isfinite(step_size):
                raise self.fail(f"doStep: communication step size {step_size} s is not finite")
            if not step_size > 0.0:
                raise self.fail(f"communication step size must be > 0 s, got {step_size}")
            raise self.fail(f"doStep from t = {current_time!r} s, but the model is at t = {model_time!r} s")

    # -- FMU state ----------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict:
        return {
            "phase": self.phase,
            "start_time": self.start_time,
            "values": {v.name: getattr(self, v.name) for v in self.interface},
            "model": self.snapshot() if self.phase in (INITIALIZING, STEPPING) else None,
        }

    # The serialized form: a format tag naming the slave class, the SHA-256 of the payload, the payload
    # (JSON of `_get_fmu_state`). pythonfmu calls the two conversions on the class. Bytes that fail a
    # check deserialize to an invalid marker (an exception here would be fmi2Fatal and end the
    # instance) that fmi2SetFMUstate refuses; the shim asks `state_bytes_problem` first, so that
    # fmi2DeSerializeFMUstate itself is fmi2Error with the reason.
    STATE_FORMAT = b"clutch-fmu-state/1"

    @classmethod
    def _state_tag(cls) -> bytes:
        return cls.STATE_FORMAT + b" " + cls.__name__.encode()

    @classmethod
    def _fmu_state_to_bytes(cls, state: dict) -> bytes:
        payload = json.dumps(state, sort_keys=True).encode("utf-8")
        return b"%s\n%s\n%s" % (cls._state_tag(), hashlib.sha256(payload).hexdigest().encode(), payload)

    @classmethod
    def _decode_state(cls, data: bytes) -> dict:
        """The state in serialized bytes; ValueError naming the first problem."""
        try:
            tag, digest, payload = bytes(data).split(b"\n", 2)
        except ValueError:
            raise ValueError("not a clutch-fmu FMU state (no format tag)") from None
        if tag != cls._state_tag():
            raise ValueError(f"format tag {tag[:60]!r} is not {cls._state_tag()!r}")
        if digest != hashlib.sha256(payload).hexdigest().encode():
            raise ValueError("checksum mismatch (corrupted bytes)")
        try:
            state = json.loads(payload.decode("utf-8"))
        except ValueError as exc:  # UnicodeDecodeError, JSONDecodeError
            raise ValueError(f"payload is not JSON: {exc}") from None
        if not isinstance(state, dict):
            raise ValueError("payload is not a JSON object")
        return state

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes) -> dict:
        try:
            return cls._decode_state(data)
        except ValueError as exc:
            return {INVALID_STATE: str(exc)}

    def state_bytes_problem(self, data: bytes) -> bool:
        """True (the reason logged as fmi2Error) if `data` is not a state this instance can restore."""
        saved = dict(self.__dict__)
        try:
            state = self._decode_state(data)
            self._check_state(state)
            self._restore_state(state)  # a trial: the model snapshot is checked against the parameters
        except (ClutchFmuError, ValueError, TypeError, KeyError) as exc:
            self.report(self.fail(f"fmi2DeSerializeFMUstate: invalid FMU state: {exc}"))
            return True
        finally:
            self.__dict__.clear()
            self.__dict__.update(saved)
        return False

    def _check_state(self, state: Any) -> None:
        """Raise ValueError unless `state` has exactly the fields `_get_fmu_state` writes, each value of
        its variable's type (Reals finite), and a model snapshot where the phase has one."""
        if not isinstance(state, dict) or set(state) != {"phase", "start_time", "values", "model"}:
            raise ValueError("not an FMU state of this slave (fields phase, start_time, values, model)")
        if state["phase"] not in PHASES:
            raise ValueError(f"unknown phase {state['phase']!r}")
        if not _is_real(state["start_time"]):
            raise ValueError(f"start_time {state['start_time']!r} is not a finite number")
        values = state["values"]
        if not isinstance(values, dict) or set(values) != set(self.by_name):
            extra = sorted(set(values) - set(self.by_name)) if isinstance(values, dict) else []
            unknown = f" (unknown: {extra[:5]})" if extra else ""
            raise ValueError(f"values are not exactly this FMU's variables{unknown}")
        for name, value in values.items():
            kind = self.by_name[name].type
            ok = (_is_real(value) if kind == "Real" else isinstance(value, bool) or value in (0, 1)
                  if kind == "Boolean" else isinstance(value, int) and not isinstance(value, bool))
            if not ok:
                raise ValueError(f"{name} = {value!r} is not a valid {kind}")
        if (state["model"] is None) != (state["phase"] not in (INITIALIZING, STEPPING)):
            presence = "no" if state["model"] is None else "a"
            raise ValueError(f"phase '{state['phase']}' with {presence} model snapshot")

    def check_snapshot(self, snap: Any) -> None:
        """Raise ValueError if `snap` (a saved `snapshot()`) cannot be restored. Default: it must have
        the shape of this instance's own snapshot (same keys, list lengths, equal strings, numbers
        finite). Called after `configure()`, so the domain objects match the restored parameters."""
        _same_shape(snap, self.snapshot(), "model")

    def _set_fmu_state(self, state: dict) -> None:
        """All or nothing: the state is checked, then applied; if applying fails, every attribute is
        put back as it was (configure() builds new domain objects, so the old ones are untouched)."""
        if isinstance(state, dict) and INVALID_STATE in state:
            self.report(self.fail(f"fmi2SetFMUstate: invalid FMU state: {state[INVALID_STATE]}"))
            return
        saved = dict(self.__dict__)
        try:
            self._check_state(state)
            self._restore_state(state)
        except (ClutchFmuError, KeyError, TypeError, ValueError) as exc:
            self.__dict__.clear()
            self.__dict__.update(saved)
            self.report(self.fail(f"fmi2SetFMUstate: invalid FMU state: {exc}"))

    def _restore_state(self, state: dict) -> None:
        for name, value in state["values"].items():
            setattr(self, name, value)
        self.phase = PHASES[state["phase"]]  # the module's own string objects: hot paths compare with `is`
        self.start_time = float(state["start_time"])
        if state["model"] is not None:
            self.configure()
            self.check_snapshot(state["model"])
            self.restore(state["model"])
        for name, value in state["values"].items():  # outputs exactly as saved
            setattr(self, name, value)


INVALID_STATE = "clutch-fmu: invalid state"  # the key of what undecodable bytes deserialize to


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _same_shape(value: Any, template: Any, where: str) -> None:
    """Raise ValueError unless `value` has the shape of `template` (JSON values)."""
    if isinstance(template, dict):
        if not isinstance(value, dict) or set(value) != set(template):
            raise ValueError(f"{where}: fields are not {sorted(template)}")
        for key in template:
            _same_shape(value[key], template[key], f"{where}.{key}")
    elif isinstance(template, (list, tuple)):
        if not isinstance(value, list) or (template and len(value) != len(template)):
            raise ValueError(f"{where}: not a list of {len(template)}")
        for k, item in enumerate(value):
            if template:
                _same_shape(item, template[k], f"{where}[{k}]")
            elif not (isinstance(item, str) or _is_real(item)):
                raise ValueError(f"{where}[{k}] = {item!r} is not a string or finite number")
    elif isinstance(template, str):
        if value != template:
            raise ValueError(f"{where} = {value!r}, expected {template!r}")
    elif isinstance(template, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{where} = {value!r} is not a boolean")
    elif isinstance(template, int):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ValueError(f"{where} = {value!r} is not an integer")
    elif isinstance(template, float) or template is None:
        if not (_is_real(value) or (template is None and value is None)):
            raise ValueError(f"{where} = {value!r} is not a finite number")
    else:
        raise ValueError(f"{where}: unexpected value {value!r}")
