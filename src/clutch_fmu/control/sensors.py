"""The controller's measurement chain: optional seeded Gaussian sensor noise, then the ADC.

Noise (off unless given) is drawn per sample, position first, from numpy's PCG64 generator with a
fixed seed, so a run is repeatable bit for bit and the generator's state is part of the controller's
snapshot. The ADC quantizes over its ranges (`adc.Quantizer`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .adc import Quantizer
from .settings import AdcSettings


@dataclass(frozen=True)
class SensorNoise:
    """Gaussian sensor noise before the ADC: rms position [m] and current [A], and the RNG seed."""

    position: float = 0.0
    current: float = 0.0
    seed: int = 0


PAPER_NOISE = SensorNoise(position=2e-6, current=0.05, seed=1)  # docs/specification.md#sensors: 2 um, 50 mA


class Sensors:
    """measure(true position [m], true current [A]) -> the controller's samples of them."""

    def __init__(self, adc: AdcSettings, noise: SensorNoise | None = None):
        self.position_adc = Quantizer(adc.position_min, adc.position_max, adc.position_bits, adc.enabled)
        self.current_adc = Quantizer(adc.current_min, adc.current_max, adc.current_bits, adc.enabled)
        self.noise = noise if noise is not None and (noise.position > 0.0 or noise.current > 0.0) else None
        self._rng = np.random.Generator(np.random.PCG64(self.noise.seed)) if self.noise else None

    def measure(self, position: float, current: float) -> tuple[float, float]:
        if self._rng is not None:
            draw = self._rng.standard_normal(2)
            position += float(draw[0]) * self.noise.position
            current += float(draw[1]) * self.noise.current
        return self.position_adc(position), self.current_adc(current)

    def quantize(self, position: float, current: float) -> tuple[float, float]:
        """The ADC alone (no noise drawn): for resets at rest."""
        return self.position_adc(position), self.current_adc(current)

    def snapshot(self) -> dict | None:
        return self._rng.bit_generator.state if self._rng is not None else None

    def restore(self, state: dict | None) -> None:
        if self._rng is not None and state is not None:
            self._rng.bit_generator.state = state
