"""Observers: what the master tells at fixed points of a run, after libcosim's `observer` interface.

The master (`cosim.master.algorithm.Master.run`) calls each observer's `simulation_initialized` once
initialization is done and the values at the start time are exchanged, and `step_complete` after every
base step once the values at the new time are exchanged. Before the run, `observed` says which Real
variables of which components the observer reads: the master gets them with the exchanged outputs
(libcosim's `expose_for_getting`). `TimeSeriesObserver` is the recording of `System.run`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from .plan import NS_PER_S

if TYPE_CHECKING:
    from .algorithm import Master

# what is recorded: (component, or None for a system output connector; its variable; scale; offset)
Source = tuple[str | None, str, float, float]


class Observer:
    """Does nothing at every point; a subclass overrides what it needs."""

    def observed(self) -> Mapping[str, Sequence[str]]:
        """Component -> the variables this observer reads (Real, Integer, Enumeration or Boolean)."""
        return {}

    def simulation_initialized(self, master: Master) -> None:
        """Initialization is done and the values at `master.time_ns` (the start) are exchanged."""

    def step_complete(self, time_ns: int) -> None:
        """A base step is done and the values at `time_ns` [ns] are exchanged."""


class TimeSeriesObserver(Observer):
    """Writes a row `write(time [s], values)` of `sources` at the start, every `interval_ns` after it and
    at `stop_ns`: each value `scale * variable + offset` (the variable itself if the map is identity).
    The C kernel writes the same rows a block at a time through `write_rows` when given."""

    def __init__(self, write: Callable[[float, list[float]], None], sources: Sequence[Source],
                 start_ns: int, interval_ns: int, stop_ns: int,
                 write_rows: Callable[[np.ndarray], None] | None = None, streamed: bool = False):
        self.write, self.sources = write, list(sources)
        # the C kernel's way in (`cosim.master.kernel`): a block of rows (time, values...) at once;
        # `streamed`: the rows go to a file, so blocks stay as short as the file's flushes
        self.write_rows, self.streamed = write_rows, streamed
        self.start_ns, self.interval_ns, self.stop_ns = start_ns, interval_ns, stop_ns
        self._slots: list[tuple] = []

    def observed(self) -> dict[str, list[str]]:
        wanted: dict[str, list[str]] = {}
        for component, variable, _, _ in self.sources:
            if component is not None:
                wanted.setdefault(component, []).append(variable)
        return wanted

    def simulation_initialized(self, master: Master) -> None:
        """Bind each source to the output array its value lands in, then write the row at the start."""
        feeding = {link.target.variable: link for link in master.system_outputs}
        readers = []
        for component, variable, scale, offset in self.sources:
            if component is None:  # a system output: the component output that feeds it, and its map
                link = feeding[variable]
                runtime = master.runtimes[link.source.component]
                readers.append((runtime, link.source.variable, link.scale, link.offset))
            else:
                readers.append((master.runtimes[component], variable, scale, offset))
        self._slots = [(*rt.out_slots[var], s, o, (s, o) == (1.0, 0.0)) for rt, var, s, o in readers]
        self.step_complete(master.time_ns)

    def step_complete(self, time_ns: int) -> None:
        if (time_ns - self.start_ns) % self.interval_ns == 0 or time_ns == self.stop_ns:
            self.write(
                time_ns / NS_PER_S,
                [values[i] if same else s * values[i] + o for values, i, s, o, same in self._slots],
            )
