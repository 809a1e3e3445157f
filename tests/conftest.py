"""Shared fixtures: the plant parameters and the FMUs, built once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from clutch_fmu.plant.parameters import load_actuator

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def params():
    return load_actuator(ROOT / "models" / "actuator.toml")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    from clutch_fmu.build import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def actuator_fmu(fmu_dir) -> Path:
    return fmu_dir / "ClutchActuator.fmu"
