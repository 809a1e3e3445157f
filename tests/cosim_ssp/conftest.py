"""Fixtures of the SSP reader's tests: the C FMUs, built once."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory) -> Path:
    """The C PID controller and the C plant, built once for these tests."""
    from clutch_fmu.build import build_all

    out = tmp_path_factory.mktemp("ssp_fmus")
    build_all(out, ["PIDControllerC", "ClutchActuatorC"])
    return out


@pytest.fixture()
def pid_fmu(c_fmus) -> Path:
    return c_fmus / "PIDControllerC.fmu"
