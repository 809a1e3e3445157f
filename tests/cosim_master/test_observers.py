"""Observers and manipulators (libcosim's interfaces): the master calls them at their fixed points, the
recording is an observer and the system's inputs a manipulator, and a run with extra ones gives what
the same run computes without them."""

from __future__ import annotations

import numpy as np
import pytest
from cosim_systems import clutch_loop

from cosim.errors import CosimError
from cosim.master.fmu import LIVE_INSTANCES
from cosim.master.manipulators import Manipulator
from cosim.master.observers import Observer
from cosim.master.system import System


def reference(t: float) -> float:
    return 0.006 if t >= 0.02 - 1e-12 else 0.001


@pytest.fixture
def loop(tmp_path, fmu_dir):
    """The clutch loop, plant at 5 ms and controller at 1 ms (multi-rate)."""
    path = tmp_path / "loop.ssd"
    path.write_text(clutch_loop(fmu_dir, plant_step=0.005))
    with System.load(path) as system:
        yield system


class Log(Observer, Manipulator):
    """Both interfaces; every call in order, with what the master holds then."""

    def __init__(self):
        self.calls: list[tuple] = []
        self.master = None

    def observed(self):
        return {"Plant": ["position"]}

    def simulation_initializing(self, master):
        self.master = master
        self.calls.append(("initializing", master.time_ns))

    def step_commencing(self, time_ns):
        self.calls.append(("commencing", time_ns))

    def simulation_initialized(self, master):
        self.calls.append(("initialized", master.time_ns, master.output("Plant", "position")))

    def step_complete(self, time_ns):
        self.calls.append(("complete", time_ns, self.master.output("Plant", "position")))


def test_the_fixed_points_and_what_an_observer_reads(loop):
    log = Log()
    result = loop.run(0.02, inputs={"position_ref": reference}, record=["Plant.position"],
                      observers=[log], manipulators=[log])
    base = 1_000_000
    expected = [("initializing", 0), ("commencing", 0), ("initialized", 0)]
    for k in range(1, 21):
        expected += [("commencing", k * base), ("complete", k * base)]
    assert [c[:2] for c in log.calls] == expected
    # after each exchange the observer reads what the recording wrote, bit for bit
    seen = [c[2] for c in log.calls if c[0] in ("initialized", "complete")]
    assert np.array_equal(seen, result.data["Plant.position"]) and result.steps == 20
    assert np.ptp(seen) > 0  # the plant moves: a weak reading would pass a constant


class Offset(Manipulator):
    """Adds `offset` to the controller's position_ref after the system inputs wrote it."""

    def __init__(self, offset: float):
        self.offset, self.master = offset, None

    def simulation_initializing(self, master):
        self.master = master
        self.step_commencing(master.time_ns)

    def step_commencing(self, time_ns):
        self.master.set_input("Controller", "position_ref", reference(time_ns / 1e9) + self.offset)


def test_a_manipulator_after_the_inputs_changes_what_the_components_see(loop):
    """Manipulators run in order at the start and before every exchange: a reference shifted by a
    manipulator gives, bit for bit, the run whose input signal is shifted."""
    record = ["position", "Controller.u"]
    shifted = loop.run(0.06, inputs={"position_ref": lambda t: reference(t) + 0.002}, record=record)
    manipulated = loop.run(0.06, inputs={"position_ref": reference}, record=record,
                           manipulators=[Offset(0.002)])
    plain = loop.run(0.06, inputs={"position_ref": reference}, record=record)
    assert np.array_equal(manipulated.data, shifted.data)
    assert not np.array_equal(manipulated.data["position"], plain.data["position"])


def test_a_missing_input_signal_is_refused_before_any_instance(loop, tmp_path):
    out = tmp_path / "out.csv"
    with pytest.raises(CosimError, match=r"system input\(s\) position_ref have no signal"):
        loop.run(0.01, out=out)
    assert not LIVE_INSTANCES and not out.exists()
