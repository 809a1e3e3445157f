"""One error hierarchy: every exception class clutch_fmu defines derives from ClutchFmuError, so a
caller catches the package's errors with one class (BuildError and IntegrationError stay
RuntimeErrors too, as they were)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import clutch_fmu
from clutch_fmu.errors import BuildError, ClutchFmuError, IntegrationError, ParameterError


def _exception_classes() -> dict[str, type]:
    found = {}
    for info in pkgutil.walk_packages(clutch_fmu.__path__, "clutch_fmu."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == info.name:
                found[f"{info.name}.{name}"] = obj
    return found


def test_every_exception_of_the_package_is_a_clutch_fmu_error():
    classes = _exception_classes()
    assert {"clutch_fmu.errors.BuildError", "clutch_fmu.errors.IntegrationError"} <= set(classes)
    outside = sorted(name for name, cls in classes.items() if not issubclass(cls, ClutchFmuError))
    assert outside == []


def test_the_moved_errors_are_caught_as_before():
    assert issubclass(BuildError, RuntimeError) and issubclass(IntegrationError, RuntimeError)
    assert issubclass(ParameterError, ValueError)
    from clutch_fmu.fmi_export.toolchain import BuildError as ToolchainBuildError
    from clutch_fmu.plant.rodas import IntegrationError as RodasIntegrationError

    assert ToolchainBuildError is BuildError and RodasIntegrationError is IntegrationError
