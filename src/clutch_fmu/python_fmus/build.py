"""Build the pythonfmu FMUs (ClutchActuator, TripleStepController, PIDController); `clutch_fmu.build`
runs this and the C FMUs' build for `clutch-fmu build [--out DIR]`.

Each FMU is assembled here rather than by pythonfmu's FmuBuilder, for three reasons: the
modelDescription.xml must be complete (units, dependencies, InitialUnknowns: `model_description.py`),
the linux64 binary is the status shim in front of pythonfmu's wrapper (`python_fmus/shim/status_shim.c`), and
the archive must be reproducible (sorted entries, fixed timestamps, a content-derived GUID).
The layout is pythonfmu's: resources/slavemodule.txt names the entry module, resources/ holds the
Python code (this package, pythonfmu's own modules) and the parameter data, binaries/ the wrappers.
"""

from __future__ import annotations

import hashlib
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pythonfmu

from .. import __version__
from ..datafile import models_dir
from ..errors import BuildError
from ..fmi_export.archive import content_digest, write_archive
from ..fmi_export.model_description import ModelInfo, model_description_xml
from ..fmi_export.toolchain import FMI2_HEADERS, c_compiler
from ..fmi_export.variables import Variable
from ..plant.parameters import load_actuator

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # the clutch_fmu package
PYTHONFMU_DIR = Path(pythonfmu.__file__).resolve().parent
SHIM_SOURCE = PACKAGE_DIR / "python_fmus" / "shim" / "status_shim.c"


@dataclass(frozen=True)
class FmuSpec:
    """What makes one FMU: its name, the slave class behind it, its interface and data files."""

    name: str
    slave_module: str
    slave_class: str
    description: str
    variables: Callable[[], list[Variable]]
    data_files: tuple[str, ...]
    default_step: float = 1e-3

    def build(self, out_dir: Path) -> Path:
        """Build this FMU into out_dir; return its path."""
        return build_fmu(self, out_dir)


def _actuator_variables() -> list[Variable]:
    from .actuator_slave import actuator_variables
    return actuator_variables(load_actuator(models_dir() / "actuator.toml"))


def _triple_step_variables() -> list[Variable]:
    from .controller_slave import triple_step_variables
    return triple_step_variables()


def _pid_variables() -> list[Variable]:
    from .controller_slave import pid_variables
    return pid_variables()


CONTROLLER_DATA = ("controller.toml", "actuator.toml", "va_map.csv")

FMUS: dict[str, FmuSpec] = {
    "ClutchActuator": FmuSpec(
        "ClutchActuator", "clutch_fmu.python_fmus.actuator_slave", "ActuatorSlave",
        "Electric clutch actuator plant (DC motor, ball screw, diaphragm spring; Gao et al. 2014), "
        "variable-step Rodas3 inside each communication step",
        _actuator_variables, ("actuator.toml", "va_map.csv")),
    "TripleStepController": FmuSpec(
        "TripleStepController", "clutch_fmu.python_fmus.controller_slave", "TripleStepSlave",
        "Triple-step nonlinear position controller of the clutch actuator (Gao et al. 2014), sampled "
        "with zero-order hold; default variant on a model-based state observer",
        _triple_step_variables, CONTROLLER_DATA),
    "PIDController": FmuSpec(
        "PIDController", "clutch_fmu.python_fmus.controller_slave", "PidSlave",
        "PID baseline of Gao et al. 2014 (gains in percent duty, filtered derivative, anti-windup), "
        "sampled with zero-order hold",
        _pid_variables, CONTROLLER_DATA),
}


def shipped_package() -> str:
    """The name this package travels under inside an FMU: `clutch_fmu_<hash of its code>`.

    Every FMU runs the code it ships, not whatever `clutch_fmu` a host process has imported already
    (the project's own, or another FMU's from a folder a host has deleted since: fmpy's simulate_fmu
    removes its extraction folder after each run). The package uses relative imports only.
    """
    return package_name(package_code())


def package_code() -> dict[str, bytes]:
    """This package's Python files (path relative to it -> content), read once per build."""
    return {p.relative_to(PACKAGE_DIR).as_posix(): p.read_bytes() for p in python_files(PACKAGE_DIR)}


def package_name(code: dict[str, bytes]) -> str:
    digest = hashlib.sha256()
    for rel, data in code.items():
        digest.update(rel.encode() + b"\0" + data)
    return f"clutch_fmu_{digest.hexdigest()[:12]}"


def entry_module(spec: FmuSpec, package: str | None = None) -> str:
    """The module pythonfmu's loader imports from resources/ (named in slavemodule.txt).

    pythonfmu 0.7.0's loader imports it once, then at every fmi2Instantiate executes its text again
    with the module's dict as globals and a fresh dict as locals, and takes, of the classes it finds
    in the locals, the one with Fmi2Slave deepest in its MRO, by name, from the module. It leaks the
    MRO list of every class it looks at (and with it the class). So the text binds exactly one
    class in those locals, the same class object every time, defined once at the first import.
    """
    package = package or shipped_package()
    slave_module = spec.slave_module.replace("clutch_fmu.", package + ".", 1)
    return (
        f'"""Entry module of the {spec.name} FMU (generated by clutch-fmu build).\n\n'
        f"pythonfmu's loader imports this module and takes its Fmi2Slave subclass {spec.name}.\n"
        '"""\n\n'
        "import sys\n\n"
        "import os\n\n"
        "# The package may be cached from an FMU copy whose folder a host has removed since (fmpy's\n"
        "# simulate_fmu deletes its extraction folder): then import it again from this copy.\n"
        f'_cached = sys.modules.get("{package}")\n'
        'if _cached is not None and not os.path.exists(getattr(_cached, "__file__", None) or ""):\n'
        f'    for _name in [n for n in sys.modules if n == "{package}" or n.startswith("{package}.")]:\n'
        "        del sys.modules[_name]\n\n"
        f"import {slave_module} as _slave_module  # noqa: E402\n\n"
        "# pythonfmu 0.7.0's loader executes this file again at every fmi2Instantiate and then releases\n"
        "# a reference to the module's globals that it never took (PythonFMU issue #228: the second\n"
        "# instance crashes). Taking one reference per execution keeps the module alive.\n"
        'globals().setdefault("_loader_references", []).append(globals())\n\n'
        "# It also inserts resources/ into sys.path at every instantiation: drop the repeats.\n"
        "sys.path[:] = list(dict.fromkeys(sys.path))\n\n"
        "# One class, defined at the first import; each later execution binds that same class (the\n"
        "# loader leaks a list per class it inspects, and would keep a new class per instance alive).\n"
        "# Defined again only when the package was imported anew (by this FMU or another one of the\n"
        "# package): a slave of the old class would register in the old slave_base, where the shim's\n"
        "# fast calls never look. Bound in the module too: the loader takes the class from there.\n"
        'if globals().get("_fmu_base") is not _slave_module:\n'
        f"    class {spec.name}(_slave_module.{spec.slave_class}):\n"
        f'        """{spec.description}"""\n\n'
        f'    globals()["_fmu_class"], globals()["_fmu_base"] = {spec.name}, _slave_module\n'
        f'{spec.name} = globals()["{spec.name}"] = globals()["_fmu_class"]\n'
    )


def python_files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def _requirements() -> str:
    import numpy
    import scipy
    return (f"# Python packages the {__package__} FMUs import (install: pythonfmu deploy -f X.fmu)\n"
            f"numpy>={numpy.__version__.split('.')[0]}.0\nscipy>={'.'.join(scipy.__version__.split('.')[:2])}\n")


def compile_shim(dest: Path, package: str, guid: str) -> None:
    """Compile the status shim to `dest` with the system's C compiler (gcc or cc); its fast calls
    take the slaves' methods from `package`.python_fmus.slave_base (`claim_fast_calls`), and its
    fmi2Instantiate refuses any GUID but `guid` (pythonfmu's library takes any).

    Without the shim a pythonfmu FMU cannot report bad input as fmi2Error, so there is no fallback:
    the build stops. Only linux64 is built: the shim is not compiled for other platforms.
    """
    registry = f"{package}.python_fmus.slave_base"
    cmd = [c_compiler("the FMU's status shim"), "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror",
           f"-I{FMI2_HEADERS}", f'-DSLAVE_REGISTRY="{registry}"', f'-DMODEL_GUID="{guid}"', "-o", str(dest),
           str(SHIM_SOURCE), "-ldl"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"{SHIM_SOURCE}: compiling the status shim failed: {result.stderr.strip()}")


def _files(spec: FmuSpec) -> tuple[dict[str, bytes], str]:
    """(archive name -> content, everything but modelDescription.xml and the binary; the package name)."""
    files: dict[str, bytes] = {}
    # the code is read once: its hash names the package and the entry module imports that name
    code = package_code()
    package = package_name(code)
    files["resources/slavemodule.txt"] = spec.name.encode()
    files[f"resources/{spec.name}.py"] = entry_module(spec, package).encode()
    files["resources/requirements.txt"] = _requirements().encode()
    for path in python_files(PYTHONFMU_DIR):
        rel = path.relative_to(PYTHONFMU_DIR)
        if rel.parts[0] != "tests":
            files[f"resources/pythonfmu/{rel.as_posix()}"] = path.read_bytes()
    for rel, data in code.items():
        files[f"resources/{package}/{rel}"] = data
    for name in spec.data_files:
        source = models_dir() / name
        if not source.is_file():
            raise BuildError(f"{source}: data file of {spec.name} not found")
        files[f"resources/models/{name}"] = source.read_bytes()
    wrapper = PYTHONFMU_DIR / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    files["binaries/linux64/pythonfmu-export.so"] = wrapper.read_bytes()
    return files, package


def build_fmu(spec: FmuSpec, out_dir: Path) -> Path:
    """Build one FMU into out_dir; return its path.

    The GUID covers the description, the files and the shim's source, not the shim's binary: the binary
    is compiled with the GUID in it (as the C FMUs' build does), so that it refuses any other.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    files, package = _files(spec)
    info = ModelInfo(model_name=spec.name, description=spec.description,
                     generation_tool=f"clutch-fmu {__version__} (pythonfmu {pythonfmu.__version__})",
                     version=__version__, default_step=spec.default_step)
    provisional = {**files, "status_shim.c": SHIM_SOURCE.read_bytes()}
    description = model_description_xml(info, spec.variables(), content_digest(provisional))
    guid = description.split(b'guid="', 1)[1].split(b'"', 1)[0].decode()
    with tempfile.TemporaryDirectory(prefix="clutch_fmu_build_") as tmp:
        shim = Path(tmp) / f"{spec.name}.so"
        compile_shim(shim, package, guid)
        files[f"binaries/linux64/{spec.name}.so"] = shim.read_bytes()
    files["modelDescription.xml"] = description
    return write_archive(out_dir / f"{spec.name}.fmu", files)
