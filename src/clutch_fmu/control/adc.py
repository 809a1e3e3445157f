"""The controller's analog-to-digital conversion: uniform quantization over a range, clamped.

    q(x) = lo + lsb * clamp(round((x - lo) / lsb), 0, 2^bits - 1),  lsb = (hi - lo) / 2^bits

Rounding is half-to-even (Python's `round`), deterministic. Switched off, q(x) = x.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Quantizer:
    low: float
    high: float
    bits: int
    enabled: bool = True

    @property
    def lsb(self) -> float:
        """One count [unit of the signal]."""
        return (self.high - self.low) / (1 << self.bits)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_conversion", (self.low, self.lsb, (1 << self.bits) - 1))  # bound once

    def __call__(self, x: float) -> float:
        if not self.enabled:
            return x
        low, lsb, top = self._conversion
        count = round((x - low) / lsb)
        return low + lsb * (0 if count < 0 else top if count > top else count)

    @property
    def noise_variance(self) -> float:
        """lsb^2 / 12 if enabled, else 0: the quantization's share of the measurement noise."""
        return self.lsb**2 / 12.0 if self.enabled else 0.0
