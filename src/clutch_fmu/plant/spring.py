"""Diaphragm-spring load Fs(x1) [N] on the release bearing (paper Fig. 4, Sec. III-E, eq. 35).

Fs(x) = c3 x^3 + c2 x^2 + c1 x + c0 (x in m, SI coefficients; the paper's are per mm) for x >= x0
and 0 below: the polynomial is negative on 0.075...1.956 mm where the spring is not yet deflected,
so the contact point x0 is the root where it turns positive. Fs is continuous at x0 by construction.
Positive Fs pushes towards smaller positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_CONTACT_POSITION = 0.02  # m: a contact point beyond the 17 mm stroke means the data are wrong


@dataclass(frozen=True)
class SpringLoad:
    """Spring load polynomial with its contact point `x0` [m]."""

    c0: float
    c1: float
    c2: float
    c3: float
    x0: float

    @classmethod
    def from_coefficients(cls, c0: float, c1: float, c2: float, c3: float) -> SpringLoad:
        """Find x0, the smallest root in [0, 20 mm] where the polynomial rises through zero."""
        roots = np.roots([c3, c2, c1, c0]) if c3 != 0 else np.roots([c2, c1, c0])
        candidates = sorted(
            r.real for r in roots
            if abs(r.imag) < 1e-12 and 0.0 <= r.real <= MAX_CONTACT_POSITION
            and 3 * c3 * r.real**2 + 2 * c2 * r.real + c1 > 0.0
        )
        if not candidates:
            raise ValueError("spring polynomial has no contact point (rising root) within 0..20 mm")
        return cls(c0, c1, c2, c3, float(candidates[0]))

    @classmethod
    def from_parameters(cls, p) -> SpringLoad:
        """The load of plant parameters `p`: the polynomial times p.spring_scale, x0 that of the
        unscaled polynomial (a root of both; found once, so a scale leaves it bit for bit)."""
        spring = cls.from_coefficients(p.spring_c0, p.spring_c1, p.spring_c2, p.spring_c3)
        s = p.spring_scale
        return cls(s * p.spring_c0, s * p.spring_c1, s * p.spring_c2, s * p.spring_c3, spring.x0)

    def lowest_beyond_contact(self, upper: float) -> tuple[float, float]:
        """(x [m], Fs(x) [N]) where the polynomial is lowest on (x0, upper]: at `upper` or at a local
        minimum inside (roots of dFs/dx, eq. 35). (upper, 0) if upper <= x0 (no spring in the stroke)."""
        if upper <= self.x0:
            return upper, 0.0
        points = [upper]
        slope = np.roots([3.0 * self.c3, 2.0 * self.c2, self.c1]) if self.c3 != 0.0 or self.c2 != 0.0 else []
        points += [float(r.real) for r in slope if abs(r.imag) < 1e-12 and self.x0 < r.real < upper]
        return min(((x, self.force(x)) for x in points), key=lambda p: p[1])

    def force(self, x: float) -> float:
        """Fs(x) [N], eq. (Fig. 4) with the x0 clamp."""
        if x < self.x0:
            return 0.0
        return ((self.c3 * x + self.c2) * x + self.c1) * x + self.c0

    def stiffness(self, x: float) -> float:
        """dFs/dx [N/m], eq. (35); 0 below x0."""
        if x < self.x0:
            return 0.0
        return (3.0 * self.c3 * x + 2.0 * self.c2) * x + self.c1
