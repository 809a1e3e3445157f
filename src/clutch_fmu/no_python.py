"""A folder that needs no Python: `clutch-fmu build --no-python --out DIR`.

DIR gets the C FMUs only (`c_fmus()`: each with its sources, a linux64 and a win64 binary), the all-C
system files with their FMUs beside them (`clutch_loop_c.ssd`, `launch_c.ssd`: the shipped ones with
each component's `source` rewritten to the FMU's file name in DIR), each packed into a self-contained
archive as well (`clutch_loop_c.ssp`, `launch_c.ssp`, `cosim pack`: what OMSimulator imports), and the
loop's reference input `clutch_reference.csv`, and `README.txt`: what to connect and set, and the
numbers step-0-10-11-0 gives with these FMUs (`studies.import_check`, run on the folder's own
clutch_loop_c.ssd as it is written). The folder can be copied anywhere, a Windows machine included:
`cosim run DIR/clutch_loop_c.ssd --input DIR/clutch_reference.csv` runs from its own location, and no
file in it needs a Python interpreter.
"""

from __future__ import annotations

import re
import shutil
import sys
import zipfile
from pathlib import Path

from cosim.atomic import atomic_write_text
from cosim.ssp.pack import pack
from cosim.ssp.ssd import read_ssd

from .c_fmus import c_fmus
from .datafile import models_dir

SYSTEMS = ("clutch_loop_c.ssd", "launch_c.ssd")  # in models/systems/: the all-C systems
INPUTS = ("clutch_reference.csv",)  # in models/systems/: the loop's reference input
PLATFORMS = ("linux64", "win64")
_SOURCE = re.compile(r'(<ssd:Component\b[^>]*?\bsource=")([^"]*/)?([^"/]+\.fmu)(")', re.S)
_NOTE = ("<!-- Written by clutch-fmu build, its no-Python folder: the FMUs of this system are the files "
         "beside it. -->\n")


def c_fmu_names(names: list[str] | None = None) -> list[str]:
    """The C FMUs to write (default all); FmuFolderError naming an FMU that needs Python."""
    from .build import FmuFolderError

    known = list(c_fmus())
    names = list(names or known)
    python = [n for n in names if n not in known]
    if python:
        raise FmuFolderError(f"--no-python: {', '.join(python)} not a C FMU (they need Python); the C FMUs: "
                         f"{', '.join(known)}")
    return names


def local_sources(text: str) -> str:
    """A system file's text with each component's FMU `source` reduced to its file name (the FMUs
    beside the file), and a comment saying so after the XML declaration."""
    text = _SOURCE.sub(lambda m: m.group(1) + m.group(3) + m.group(4), text)
    head, sep, rest = text.partition("?>\n")
    return head + sep + _NOTE + rest if sep else _NOTE + text


def missing_platforms(fmu: Path) -> list[str]:
    """The platforms of PLATFORMS the FMU has no binary for."""
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
    return [p for p in PLATFORMS if not any(n.startswith(f"binaries/{p}/") for n in names)]


def write_no_python(out: Path, names: list[str] | None = None) -> list[Path]:
    """Build the C FMUs (default all) into `out` and, when all the FMUs a system runs are there, write
    its system file and archive beside them; the paths written. An FMU without a win64 binary (no
    mingw-w64 compiler) is named on stderr."""
    from .build import build_all

    out = Path(out)
    fmus = build_all(out, c_fmu_names(names))
    for fmu in fmus:
        lacking = missing_platforms(fmu)
        if lacking:
            print(f"clutch-fmu: warning: {fmu}: no {', '.join(lacking)} binary: this folder does not run "
                  f"there", file=sys.stderr, flush=True)
    written = list(fmus)
    systems = models_dir() / "systems"
    for name in SYSTEMS:
        text = local_sources((systems / name).read_text(encoding="utf-8"))
        wanted = [m.group(3) for m in _SOURCE.finditer(text)]
        absent = [f for f in wanted if not (out / f).is_file()]
        if absent:
            print(f"clutch-fmu: note: {name} not written: {', '.join(absent)} not in {out}/", file=sys.stderr)
            continue
        ssd = out / name
        atomic_write_text(ssd, text)
        read_ssd(ssd).close()  # it loads from its new place: schema, units, every FMU found
        archive = ssd.with_suffix(".ssp")
        pack(ssd, archive)
        archive.chmod(0o644)  # as the other files (pack's temporary file is private)
        written += [ssd, archive]
    for name in INPUTS:
        written.append(Path(shutil.copyfile(systems / name, out / name)))
    if (out / SYSTEMS[0]).is_file():
        written.append(atomic_write_text(out / "README.txt", folder_readme(out / SYSTEMS[0])))
    return written


def folder_readme(loop: Path) -> str:
    """README.txt of the folder: its files, the loop's connections and parameters, and the numbers the
    loop `loop` (the folder's clutch_loop_c.ssd) gives for step-0-10-11-0 in both orderings."""
    from .studies.import_check import check_runs, import_check_text

    return "\n".join([
        "The clutch actuator loop of Gao et al. (2014) as C FMUs, written by clutch-fmu build (no-Python",
        "folder). No file here needs Python; every FMU has a linux64 and a win64 binary and its C sources.",
        "",
        "TripleStepControllerC.fmu  the triple-step controller, SI (position_ref, position [m], current [A]",
        "                           in; duty u [1] out); parameter variant: 0 default, 1 paper, 2 full,",
        "                           3 filtered; model_*: its model of the plant (SI), the observer's",
        "ClutchActuatorC.fmu        the actuator plant: duty_percent [%], load_force_N [N] in; pos_mm [mm],",
        "                           speed_mm_s [mm/s], current_A [A] out",
        "VehicleDriveline.fmu       engine, dry clutch, gearbox, vehicle (launch_c.ssd)",
        "PIDControllerC.fmu         the PID baseline, mm and percent",
        "clutch_loop_c.ssd/.ssp     controller <-> plant; launch_c.ssd/.ssp with the driveline",
        "clutch_reference.csv       the reference of step-0-10-11-0 (m, held between the rows)",
        "",
        "Connect: Plant.pos_mm -> Controller.position (x 0.001 if your tool does not convert units),",
        "Plant.current_A -> Controller.current, Controller.u -> Plant.duty_percent (x 100). Communication",
        "step 1 ms for both. Every parameter at its default gives, for step-0-10-11-0 (Gauss-Seidel: the",
        "controller reads the plant's outputs of the same instant; Jacobi: of the previous one):",
        "",
        import_check_text(check_runs(system_file=loop)),
        "",
    ])
