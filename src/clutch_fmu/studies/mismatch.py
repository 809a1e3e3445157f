"""Plant mismatch: the plant's parameters perturbed, the controller's model left nominal.

One table, `KNOBS`, says every knob once: its `--mismatch` key, its field of `Mismatch` (which is
also its sweep key, `sweep_spec.PARAMETERS`), how its value is written, and the plant parameters it
changes. Kinds:

- relative (`resistance=+35%`): the parameters times (1 + value); the value in the field is the
  fraction (+0.35);
- factor (`spring=x1.1`, or `spring=+10%`): the parameter times the factor;
- absolute (`vbat=10`, or `vbat=10V`): the parameter set to the value [V].

`mass` changes the moving mass AND the rotor inertia by the same fraction (the reflected mass
m_bar = m + (2 pi/h)^2 Jm of eq. (6a) as one knob; its meaning since the first robustness study);
`inertia` changes the rotor inertia Jm alone. Both together multiply Jm by (1 + mass)(1 + inertia).
`friction` changes every friction parameter (`FRICTION_KEYS`) by the same fraction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from ..errors import ParameterError
from ..plant.parameters import ActuatorParameters

FRICTION_KEYS = ("coulomb_friction", "motor_friction_torque", "viscous_friction", "load_friction_slope")


class Knob(NamedTuple):
    """One mismatch knob: `--mismatch` key, Mismatch field (= sweep key), kind, plant parameters, text."""

    key: str
    field: str
    kind: str  # "relative", "factor" or "absolute"
    parameters: tuple[str, ...]
    description: str


KNOBS: tuple[Knob, ...] = (
    Knob("mass", "mass", "relative", ("mass", "rotor_inertia"), "moving mass m and rotor inertia Jm"),
    Knob("friction", "friction", "relative", FRICTION_KEYS, "every friction parameter"),
    Knob("vbat", "battery_voltage", "absolute", ("battery_voltage",), "battery voltage vbat"),
    Knob("spring", "spring_scale", "factor", ("spring_scale",), "spring load Fs (contact point kept)"),
    Knob("inductance", "inductance", "relative", ("inductance",), "armature inductance La"),
    # every plant parameter a parameter (issue 19 item 3)
    Knob("resistance", "resistance", "relative", ("armature_resistance",), "armature resistance R"),
    Knob("inertia", "inertia", "relative", ("rotor_inertia",), "rotor inertia Jm alone"),
    Knob("lead", "lead", "relative", ("screw_lead",), "ball-screw lead h"),
    Knob("kt", "torque_constant", "relative", ("torque_constant",), "motor torque constant Kt"),
    Knob("kv", "back_emf_constant", "relative", ("back_emf_constant",), "motor back-EMF constant Kv"),
)
KNOB_BY_KEY = {k.key: k for k in KNOBS}
NEUTRAL = {"relative": 0.0, "factor": 1.0, "absolute": None}  # the field's value that changes nothing
_FORMS = {"relative": "..%", "factor": "x.. (or ..%)", "absolute": "..V"}
KEYS_TEXT = ", ".join(f"{k.key}={_FORMS[k.kind]}" for k in KNOBS)


@dataclass(frozen=True)
class Mismatch:
    """Plant perturbations (fields as `KNOBS` says): relative changes as fractions, `spring_scale` a
    factor, `battery_voltage` absolute [V] (None: nominal), and whether the controller measures it."""

    mass: float = 0.0  # relative: +0.2 is +20 % (mass and rotor inertia)
    friction: float = 0.0  # relative, on every friction parameter
    battery_voltage: float | None = None  # V; None: the nominal
    battery_measured: bool = True
    spring_scale: float = 1.0  # factor on Fs (the contact point stays)
    inductance: float = 0.0  # relative
    # every plant parameter a parameter (issue 19 item 3)
    resistance: float = 0.0  # relative, armature resistance
    inertia: float = 0.0  # relative, rotor inertia alone
    lead: float = 0.0  # relative, screw lead
    torque_constant: float = 0.0  # relative, Kt
    back_emf_constant: float = 0.0  # relative, Kv
    resistance_estimated: bool = False  # the controller estimates R with vbat (control/supply.py)

    @classmethod
    def parse(cls, text: str | None, battery_measured: bool = True) -> Mismatch:
        """From `mass=+20%,friction=-50%,vbat=10,spring=x1.1,resistance=+35%,inertia=+10%`: relative
        knobs in percent, vbat in volts, spring as a factor (`x1.1`) or in percent (`+10%`)."""
        values: dict[str, float] = {}
        for item in filter(None, (text or "").split(",")):
            key, sep, value = item.partition("=")
            key, value = key.strip(), value.strip()
            knob = KNOB_BY_KEY.get(key)
            if not sep or knob is None:
                raise ParameterError(f"--mismatch: '{item}' is not one of {KEYS_TEXT}")
            if knob.field in values:
                raise ParameterError(f"--mismatch: '{key}' given twice")
            try:
                values[knob.field] = _parse_value(knob.kind, value)
            except ValueError:
                raise ParameterError(f"--mismatch: '{item}': write {key}={_FORMS[knob.kind]} "
                                     f"(e.g. {_example(knob)})") from None
        return cls(**values, battery_measured=battery_measured)

    def apply(self, params: ActuatorParameters, origin: str = "--mismatch") -> ActuatorParameters:
        """The perturbed, validated plant parameters (`origin` names the source in errors)."""
        changes: dict[str, float] = {}
        for knob in KNOBS:
            value = getattr(self, knob.field)
            if value == NEUTRAL[knob.kind]:
                continue
            for name in knob.parameters:
                base = changes.get(name, getattr(params, name))
                changes[name] = value if knob.kind == "absolute" else \
                    base * value if knob.kind == "factor" else base * (1 + value)
        return params.replace(origin, **changes) if changes else params

    def changed(self) -> list[Knob]:
        """The knobs this mismatch moves, in `KNOBS` order."""
        return [k for k in KNOBS if getattr(self, k.field) != NEUTRAL[k.kind]]

    def label(self) -> str:
        """For people: "mass +20%, resistance +35%, vbat 10 V (unknown)", or "nominal"."""
        return ", ".join(self._parts(folder=False)) or "nominal"

    def slug(self) -> str:
        """A folder name: mass+20-friction-50, resistance+35, springx1.1, vbat10-unknown, or nominal."""
        return "-".join(self._parts(folder=True)) or "nominal"

    def _parts(self, folder: bool) -> list[str]:
        """Each changed knob as "resistance +35%" (folder: "resistance+35")."""
        parts = []
        for knob in self.changed():
            value = getattr(self, knob.field)
            known = "measured" if self.battery_measured else "unknown"
            if knob.kind == "absolute":
                text = f"{value:g}-{known}" if folder else f"{value:g} V ({known})"
            elif knob.kind == "factor":
                text = f"x{value:g}"
            else:
                text = _percent(value)[:-1] if folder else _percent(value)
            parts.append(knob.key + ("" if folder else " ") + text)
        if self.resistance_estimated:  # the controller's, not the plant's: said last
            parts.append("r-estimated" if folder else "R estimated")
        return parts


def mismatch_fields() -> tuple[str, ...]:
    """The Mismatch fields of the knobs (the sweep keys), in `KNOBS` order."""
    return tuple(k.field for k in KNOBS)


def _parse_value(kind: str, text: str) -> float:
    """A knob's value from its text (module docstring); ValueError if it is not of that form."""
    if kind == "absolute":
        return float(text[:-1] if text.endswith("V") else text)
    if kind == "factor" and text[:1] in ("x", "*"):
        return float(text[1:])
    if not text.endswith("%"):
        raise ValueError(text)
    fraction = float(text[:-1]) / 100.0
    return 1.0 + fraction if kind == "factor" else fraction


def _percent(fraction: float) -> str:
    """+0.35 -> "+35%", -0.125 -> "-12.5%" (at most 4 significant digits, no trailing zeros)."""
    return f"{fraction * 100:+.4g}%"


def _example(knob: Knob) -> str:
    value = {"relative": "+20%", "factor": "x1.1", "absolute": "10"}[knob.kind]
    return f"{knob.key}={value}"
