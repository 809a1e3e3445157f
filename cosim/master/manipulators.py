"""Manipulators: what changes the components' inputs at fixed points of a run, after libcosim's
`manipulator` interface.

The master (`cosim.master.algorithm.Master`) calls each manipulator's `simulation_initializing` once
every component is in initialization mode with its start values (before values are exchanged there),
and `step_commencing` before the exchange at every base-step time, the start included. A manipulator
writes an input's value into the component's exchanged input array and marks the component dirty: the
master sets it at the component's next communication point. `SystemInputs` feeds the system's input
connectors from signals (libcosim's override manipulator does the same for its root inputs).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from ..errors import CosimError
from .plan import NS_PER_S, Plan

if TYPE_CHECKING:
    from .algorithm import Master


class Manipulator:
    """Does nothing at every point; a subclass overrides what it needs."""

    def simulation_initializing(self, master: Master) -> None:
        """The components are in initialization mode at `master.time_ns` (the start)."""

    def step_commencing(self, time_ns: int) -> None:
        """The exchange at `time_ns` [ns] comes next."""


class SystemInputs(Manipulator):
    """The system's input connectors from `signals` (name -> value at time t [s]), through each link's
    linear map, at the start and before every exchange. Refuses a plan whose connected system inputs
    lack a signal."""

    def __init__(self, plan: Plan, signals: Mapping[str, Callable[[float], float]]):
        used = {link.source.variable for link in plan.links if link.source.component is None
                and not link.parameter}
        missing = [m for m in sorted(set(plan.inputs) - set(signals)) if m in used]
        if missing:
            raise CosimError(f"system input(s) {', '.join(missing)} have no signal (give --input or inputs=)")
        self.plan, self.signals = plan, dict(signals)
        self._targets: list[tuple] = []
        self._typed: list[tuple] = []

    def simulation_initializing(self, master: Master) -> None:
        """Bind every link from a system input to the input array it writes; write the start values."""
        links = [link for link in self.plan.links if link.source.component is None
                 and link.target.component is not None and not link.parameter]
        self._targets = [
            (self.signals[link.source.variable], runtime, *runtime.in_slots[link.target.variable],
             link.scale, link.offset)
            for link in links if link.type == "Real"
            for runtime in (master.runtimes[link.target.component],)
        ]
        self._typed = [  # Integer and Enumeration: the signal's value rounded; Boolean: nonzero is true
            (self.signals[link.source.variable], runtime, *runtime.in_slots[link.target.variable],
             link.type == "Boolean")
            for link in links if link.type != "Real"
            for runtime in (master.runtimes[link.target.component],)
        ]
        self.step_commencing(master.time_ns)

    def step_commencing(self, time_ns: int) -> None:
        t = time_ns / NS_PER_S
        for signal, runtime, values, index, scale, offset in self._targets:
            values[index] = scale * signal(t) + offset
            runtime.dirty = True
        for signal, runtime, values, index, boolean in self._typed:
            value = signal(t)
            values[index] = int(value != 0) if boolean else round(value)
            runtime.dirty = True
