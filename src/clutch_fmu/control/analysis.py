"""Linear analysis of the sampled-data closed loop: why `paper` oscillates and `default` does not (SI).

The loop is linearized at rest at a position X [m] with the holding current I0 = Fs(X) / ((2 pi/h) Kt)
and the duty u0 = va(I0) / vbat, and written at the sample time Ts as s(k+1) = Acl s(k):
- plant (5)-(6) linearized: spring stiffness dFs/dx (35) and viscous friction (38) kept, va slope at
  I0; Coulomb friction (36)-(37), a sign(x2), has no linearization and is LEFT OUT. Discretized
  exactly under zero-order hold (`zoh.zoh`): u is computed at t_k from the samples at t_k
  (no extra delay) and held over [t_k, t_k+1).
- controller, exactly as `TripleStepController.sample` computes it, linearized, no saturation (small
  signals), no ADC. The reference is constant, so the reference filter / set-point generator drops
  out; fs = (Kv' x2 + va'(I0) x3) / vbat, Kv' = (2 pi/h) Kv (10); A1, A2, B are frozen at the
  operating point (their variation multiplies errors that are zero at equilibrium); chi by forward
  Euler. paper/full/filtered: the position filter (34) with its exact ZOH step in the loop, x2 = y'
  (filtered) and x3 the measured current. default: the observer's correction with the constant gain
  K, its prediction replaced by the observer's linear model (4 states, with d) discretized exactly at
  X (= `StateObserver.transition` at the observer's linearization position). An approximation: the
  Jacobian of the 10-substep nonlinear prediction differs from it by up to ~10 % per entry, which moves
  the least damped pair at 8 mm from 91.8 to 93.0 rad/s (damping 0.62 both). The full law on the
  estimates with e1'' = -(linearized model acceleration).
The nominal (unsampled, unfiltered) error dynamics e1''' = A1 e1' + A2 e1'' - B u2 with u2 from (33)
give the continuous view (docs/paper-findings.md#fourfold-pole, docs/paper-findings.md#dropping-fdd).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .law import coefficients
from .model import ControllerModel
from .settings import VARIANTS, ControllerSettings, LawGains
from .triple_step import TripleStepController
from .zoh import companion_zoh, zoh

LIGHT_DAMPING = 0.1  # poles with damping below this are marked "lightly damped"


@dataclass(frozen=True)
class Pole:
    """One closed-loop eigenvalue z, s = ln(z)/Ts [1/s], natural frequency |s| [rad/s], damping [1]."""

    z: complex
    s: complex
    frequency: float
    damping: float

    @property
    def stable(self) -> bool:
        return abs(self.z) < 1.0

    @property
    def lightly_damped(self) -> bool:
        return self.damping < LIGHT_DAMPING


@dataclass(frozen=True, eq=False)
class LoopPoles:
    """The linear closed loop of one variant at one position [m] and its poles, least damped first."""

    variant: str
    position: float            # m
    sample_time: float         # s
    current: float             # A, holding current I0
    duty: float                # 1, u0 at the operating point
    states: tuple[str, ...]
    matrix: np.ndarray         # Acl, s(k+1) = Acl s(k)
    poles: tuple[Pole, ...]
    full_law: bool             # fDD e1'' kept
    nominal_polynomial: np.ndarray  # continuous error dynamics, coefficients of s^4 ... s^0
    nominal_poles: np.ndarray       # its roots [1/s]

    def least_damped(self) -> Pole:
        return least_damped_pair(self.poles)


def pole_of(z: complex, sample_time: float) -> Pole:
    """s = ln(z)/Ts (principal branch: |Im s| <= pi/Ts), frequency |s|, damping -Re(s)/|s|."""
    z = complex(z)
    if abs(z) < 1e-300:
        return Pole(z, complex(-math.inf, 0.0), math.inf, 1.0)
    s = cmath.log(z) / sample_time
    w = abs(s)
    return Pole(z, s, w, -s.real / w if w > 0.0 else 0.0)


def discrete_poles(matrix: np.ndarray, sample_time: float) -> tuple[Pole, ...]:
    """Poles of s(k+1) = matrix s(k), sorted by damping, then frequency, then Im s."""
    poles = [pole_of(z, sample_time) for z in np.linalg.eigvals(matrix)]
    return tuple(sorted(poles, key=lambda p: (round(p.damping, 12), p.frequency, p.s.imag)))


def least_damped_pair(poles: tuple[Pole, ...]) -> Pole:
    """The least damped oscillatory pole (Im s > 0, one of its pair); the least damped pole if none."""
    oscillatory = [p for p in poles if p.s.imag > 0.0]
    return min(oscillatory or poles, key=lambda p: p.damping)


# -- continuous nominal error dynamics (docs/paper-findings.md#dropping-fdd) -----------------------
def nominal_error_polynomial(gains: LawGains, a1: float, a2: float, full: bool) -> np.ndarray:
    """Characteristic polynomial (s^4 ... s^0) of e1''' = A1 e1' + A2 e1'' - B u2, chi' = e1, u2 of (33).

    With fDD: s^4 - (k2 - k3) s^3 - (k1 + k2 k3) s^2 - (k0 + k1 k3) s - k0 k3 (A1, A2 cancel; (s + p)^4 for
    the gains (45)); without fDD (39): s^4 - A2 s^3 + ... (docs/paper-findings.md#dropping-fdd). B
    cancels: it is set to 1.
    """
    fp, fi, fd, fdd = coefficients(gains, a1, a2, 1.0)
    if not full:
        fdd = 0.0
    # chi'''' = A2 chi''' + A1 chi'' - (fP chi' + fI chi + fD chi'' + fDD chi''')   (B = 1)
    return np.array([1.0, -(a2 - fdd), -(a1 - fd), fp, fi])


def continuous_error_poles(gains: LawGains, a1: float, a2: float, full: bool) -> np.ndarray:
    """Roots [1/s] of the nominal error dynamics, largest real part first; A1 [1/s^2], A2 [1/s]."""
    roots = np.roots(nominal_error_polynomial(gains, a1, a2, full))
    return roots[np.lexsort((roots.imag, -roots.real))]


# -- the sampled loop -------------------------------------------------------------------------------
def plant_model(model: ControllerModel, position: float, vbat: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of (5) linearized at rest at `position` [m], holding current, no Coulomb friction."""
    p = model.plant
    current = model.spring.force(position) / p.thrust_per_ampere
    m, la = model.mass, model.inductance
    a = np.array([
        [0.0, 1.0, 0.0],                                                                       # (5a)
        [-model.spring.stiffness(position) / m, -model.friction.viscous / m, p.thrust_per_ampere / m],  # (5b)
        [0.0, -p.emf_per_speed / la, -model.va(current)[1] / la],                               # (5c)
    ])
    return a, np.array([0.0, 0.0, vbat / la])


def observer_model(model: ControllerModel, position: float, vbat: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the observer's linear model (x1, x2, x3, d) at `position` [m], as in `observer_gain`."""
    a3, b3 = plant_model(model, position, vbat)
    a = np.zeros((4, 4))
    a[:3, :3] = a3
    a[1, 3] = -1.0 / model.mass      # d pushes like the spring
    return a, np.append(b3, 0.0)


def _filter_controller(ctrl: TripleStepController, model: ControllerModel, position: float, vbat: float):
    """(F, G, H, M, N) of the filter variants: c = (y, y', chi), z = (x1, x3)."""
    g, ts = ctrl.gains, ctrl.sample_time
    wn, xi = g.omega_n, g.xi
    w2, c1 = wn * wn, 2.0 * xi * wn
    # (34) in error coordinates e = y - r with r held: exact ZOH, the matrix of `InputShapingFilter`
    ad = np.array(companion_zoh((1.0, 2.0 * xi), wn, ts))
    a1, a2, b = model.a1(position, 0.0), model.a2(), model.gain(vbat)
    fp, fi, fd, fdd = coefficients(g, a1, a2, b)
    if not ctrl.law.full:
        fdd = 0.0                                            # (39)-(40)
    current = model.spring.force(position) / model.plant.thrust_per_ampere
    kv, dva = model.plant.emf_per_speed, model.va(current)[1]
    # filter: y+ = z1 + ad00 (y - z1) + ad01 y', y'+ = ad10 (y - z1) + ad11 y';  chi+ = chi + Ts e1, e1 = -y
    f = np.array([[ad[0, 0], ad[0, 1], 0.0], [ad[1, 0], ad[1, 1], 0.0], [-ts, 0.0, 1.0]])
    gz = np.array([[1.0 - ad[0, 0], 0.0], [-ad[1, 0], 0.0], [0.0, 0.0]])
    # u = fs + fP e1 + fI chi + fD e1' + fDD e1'' with e1 = -y, e1' = -y', e1'' = -(w2 (z1 - y) - c1 y')
    m = np.array([-fp + fdd * w2, kv / vbat - fd + fdd * c1, fi])        # (10), (32)
    n = np.array([-fdd * w2, dva / vbat])
    return f, gz, np.zeros(3), m, n, ("y", "y'", "chi")


def _observer_controller(ctrl: TripleStepController, model: ControllerModel, position: float, vbat: float):
    """(F, G, H, M, N) of `default`: c = (prior x1, x2, x3, d, chi), z = (x1, x3)."""
    ts, obs = ctrl.sample_time, ctrl.observer
    a_obs, b_obs = observer_model(model, position, vbat)
    ad, bd = zoh(a_obs, b_obs, ts)
    k = np.asarray(obs.gain)
    c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    p = np.eye(4) - k @ c                      # x_hat = P prior + K z
    a1, a2, b = model.a1(position, 0.0), model.a2(), model.gain(vbat)
    fp, fi, fd, fdd = coefficients(ctrl.gains, a1, a2, b)
    current = model.spring.force(position) / model.plant.thrust_per_ampere
    kv, dva = model.plant.emf_per_speed, model.va(current)[1]
    # u = fs(x_hat) - fP x1 - fD x2 - fDD acc(x_hat) + fI chi, acc = model acceleration (row 2 of A)
    w = np.array([-fp, kv / vbat - fd, dva / vbat, 0.0]) - fdd * a_obs[1]
    f = np.zeros((5, 5))
    f[:4, :4] = ad @ p                         # prior+ = Ad x_hat + Bd u
    f[4, :4], f[4, 4] = -ts * p[0], 1.0        # chi+ = chi - Ts x1_hat
    gz = np.vstack([ad @ k, -ts * k[0]])
    h = np.append(bd, 0.0)
    m = np.append(w @ p, fi)
    n = w @ k
    return f, gz, h, m, n, ("x1^", "x2^", "x3^", "d^", "chi")


def closed_loop_poles(settings: ControllerSettings, variant: str, position: float) -> LoopPoles:
    """The linear sampled closed loop of `variant` at rest at `position` [m] and its poles."""
    if variant not in VARIANTS:
        raise ParameterError(f"unknown variant '{variant}': choose one of {', '.join(VARIANTS)}")
    if not math.isfinite(position):
        raise ParameterError(f"position must be finite, got {position}")
    ctrl = TripleStepController(settings, variant)
    model, ts = ctrl.model, ctrl.sample_time
    vbat = settings.plant.battery_voltage
    a, b = plant_model(model, position, vbat)
    phi, gamma = zoh(a, b, ts)
    build = _observer_controller if ctrl.uses_observer else _filter_controller
    f, gz, h, m, n, names = build(ctrl, model, position, vbat)
    cm = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])     # measured: position, current
    # u = M c + N Cm x;  x+ = Phi x + Gamma u;  c+ = F c + G Cm x + H u
    ux, uc = n @ cm, m
    top = np.hstack([phi + np.outer(gamma, ux), np.outer(gamma, uc)])
    bottom = np.hstack([gz @ cm + np.outer(h, ux), f + np.outer(h, uc)])
    matrix = np.vstack([top, bottom])
    current = model.spring.force(position) / model.plant.thrust_per_ampere
    a1, a2 = model.a1(position, 0.0), model.a2()
    return LoopPoles(
        variant=variant, position=position, sample_time=ts, current=current,
        duty=model.va(current)[0] / vbat, states=("x1", "x2", "x3", *names), matrix=matrix,
        poles=discrete_poles(matrix, ts), full_law=ctrl.law.full,
        nominal_polynomial=nominal_error_polynomial(ctrl.gains, a1, a2, ctrl.law.full),
        nominal_poles=continuous_error_poles(ctrl.gains, a1, a2, ctrl.law.full))


# -- text report (the `analyze` command) -------------------------------------------------------------
def _mark(stable: bool, damping: float) -> str:
    return "UNSTABLE" if not stable else "lightly damped" if damping < LIGHT_DAMPING else ""


def format_report(loop: LoopPoles) -> str:
    """A table of the sampled loop's poles and the continuous nominal error poles of one variant."""
    lines = [f"variant '{loop.variant}' at {loop.position * 1e3:g} mm "
             f"(holding current {loop.current:.3f} A, duty {loop.duty:.4f}, "
             f"Ts {loop.sample_time * 1e3:g} ms, "
             f"{'full law (31)-(32)' if loop.full_law else 'law (39)-(40), no fDD'})",
             "  sampled closed loop (Coulomb friction left out):",
             f"  {'z':>24} {'s [1/s]':>26} {'|s| [rad/s]':>12} {'damping':>8}"]
    for p in loop.poles:
        z = f"{p.z.real:+.5f} {p.z.imag:+.5f}j"
        s = f"{p.s.real:+10.2f} {p.s.imag:+10.2f}j" if math.isfinite(p.frequency) else "-inf"
        lines.append(f"  {z:>24} {s:>26} {p.frequency:12.2f} {p.damping:8.3f}  {_mark(p.stable, p.damping)}"
                     .rstrip())
    pair = loop.least_damped()
    lines.append(f"  least damped: {pair.frequency:.1f} rad/s ({pair.s.imag / (2 * math.pi):.1f} Hz), "
                 f"damping {pair.damping:.3f}")
    c = loop.nominal_polynomial
    lines.append(f"  continuous nominal error dynamics: s^4 {c[1]:+.4g} s^3 {c[2]:+.4g} s^2 {c[3]:+.4g} s "
                 f"{c[4]:+.4g}")
    for s in loop.nominal_poles:
        w = abs(s)
        damping = -s.real / w if w > 0.0 else 0.0
        lines.append(f"  {'':>24} {s.real:+10.2f} {s.imag:+10.2f}j {w:12.2f} {damping:8.3f}  "
                     f"{_mark(s.real < 0.0, damping)}".rstrip())
    return "\n".join(lines)
