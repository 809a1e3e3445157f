"""Helpers of the kernel tests (tests/cosim_master/test_kernel*.py): a system run under each kernel with
what it left (Result or error, CSV text, sidecar), the systems they run (absolute FMU paths), the Signals
FMU built over a copy of cfmu.c that writes every FMI call it gets to a trace file, and the run a
supervised child makes (module level: pickled by reference)."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from cosim_systems import FOOTER, HEADER
from typed_systems import SIGNALS, element, link, ssd, typed_connector

from clutch_fmu.c_fmus.build import CFMU_DIR, COMMON, CFmuSpec, build_c_fmu
from cosim.errors import CosimError
from cosim.master.system import Result, System
from cosim.results import sidecar_path

from conftest import ROOT

KERNELS = ("c", "python")
SYSTEMS = ROOT / "models" / "systems"
REFERENCE_CSV = SYSTEMS / "clutch_reference.csv"
TRACE_VARIABLE = "CFMU_TRACE"  # the traced FMU appends each call to the file this variable names


# -- a run under each kernel ----------------------------------------------------------------------------
@dataclass
class Run:
    """What one run left: its Result (None if it failed), its error, the CSV text and the sidecar (without
    its "table", the CSV's name)."""

    kernel: str
    result: Result | None
    error: CosimError | None
    csv: str
    sidecar: dict


def run_under(kernel: str, path: Path, out: Path, load: dict | None = None, **run) -> Run:
    """Load `path` (System.load keywords `load`) and run it with `kernel`, the CSV into `out`."""
    result = error = None
    with System.load(path, **(load or {})) as system:
        try:
            result = system.run(out=out, kernel=kernel, **run)
        except CosimError as exc:
            error = exc
    sidecar = json.loads(sidecar_path(out).read_text(encoding="utf-8")) if sidecar_path(out).exists() else {}
    sidecar.pop("table", None)  # the CSV's own name
    return Run(kernel, result, error, out.read_text(encoding="utf-8") if out.exists() else "", sidecar)


def both(path: Path, folder: Path, load: dict | None = None, **run) -> dict[str, Run]:
    """The run under each kernel (each on a fresh System, CSV in `folder`/<kernel>.csv)."""
    folder.mkdir(parents=True, exist_ok=True)
    runs = {k: run_under(k, path, folder / f"{k}.csv", load, **run) for k in KERNELS}
    for kernel, done in runs.items():
        assert done.result is None or done.result.kernel == kernel, (kernel, done.result.kernel)
    return runs


def assert_same(runs: dict[str, Run]) -> Result:
    """Both runs succeeded with the same values bit for bit, the same CSV text and sidecar; C's Result."""
    c, python = runs["c"], runs["python"]
    assert c.error is None and python.error is None, (c.error, python.error)
    assert c.result.data.dtype == python.result.data.dtype
    assert c.result.data.tobytes() == python.result.data.tobytes()
    assert (c.result.steps, c.result.rows, c.result.last_time) == \
        (python.result.steps, python.result.rows, python.result.last_time)
    assert c.csv == python.csv and c.csv.count("\n") == c.result.rows + 1
    assert c.sidecar == python.sidecar
    assert c.sidecar["status"] == "complete"
    return c.result


def assert_same_failure(runs: dict[str, Run], kind: type[CosimError]) -> CosimError:
    """Both runs failed with the same error (type, text, unit, call, time), kept the same rows, marked
    the CSV incomplete with the error line; C's error."""
    c, python = runs["c"], runs["python"]
    assert c.result is None and python.result is None
    assert type(c.error) is type(python.error) and isinstance(c.error, kind), (c.error, python.error)
    assert str(c.error) == str(python.error)
    assert "\n" not in str(c.error)
    for attribute in ("unit", "function", "status", "time", "variable"):
        assert getattr(c.error, attribute, None) == getattr(python.error, attribute, None), attribute
    assert c.csv == python.csv
    assert c.sidecar == python.sidecar
    assert c.sidecar["status"] == "incomplete" and c.sidecar["error"] == str(c.error)
    return c.error


def csv_times(text: str) -> list[float]:
    """The time column of a CSV's text (every line complete: as many cells as the header)."""
    lines = text.splitlines()
    width = len(lines[0].split(","))
    assert all(len(line.split(",")) == width for line in lines[1:]), "a row without every column"
    return [float(line.split(",", 1)[0]) for line in lines[1:]]


# -- systems --------------------------------------------------------------------------------------------
def all_c_loop(folder: Path, fmu_dir: Path, plant_step: float = 0.001) -> Path:
    """models/systems/clutch_loop_c.ssd with its FMU sources in `fmu_dir` (the plant at `plant_step`)."""
    text = (SYSTEMS / "clutch_loop_c.ssd").read_text(encoding="utf-8")
    assert text.count('source="../../fmus/') == 2
    text = text.replace('source="../../fmus/', f'source="{fmu_dir.resolve()}/')
    if plant_step != 0.001:
        plant = text.index('<ssd:Component name="Plant"')
        hint = text.index('<osp:StepSizeHint value="0.001"/>', plant)
        text = text[:hint] + f'<osp:StepSizeHint value="{plant_step!r}"/>' + text[hint + 33:]
    path = folder / f"clutch_loop_c_{plant_step:g}.ssd"
    path.write_text(text, encoding="utf-8")
    return path


def clutch_loop_file(folder: Path, controller: Path, plant: Path) -> Path:
    """models/systems/clutch_loop.ssd with the FMUs `controller` and `plant` (each by absolute path)."""
    text = (SYSTEMS / "clutch_loop.ssd").read_text(encoding="utf-8")
    for name, fmu in (("TripleStepController", controller), ("ClutchActuator", plant)):
        old = f'source="../../fmus/{name}.fmu"'
        assert text.count(old) == 1, old
        text = text.replace(old, f'source="{Path(fmu).resolve()}"')
    path = folder / f"loop_{Path(controller).stem}_{Path(plant).stem}.ssd"
    path.write_text(text, encoding="utf-8")
    return path


def typed_chain(folder: Path, fmu: Path, steps: tuple[float, float, float] = (0.01, 0.01, 0.01)) -> Path:
    """System inputs b (Boolean), k (Integer), x (Real) -> A -> B -> C (Signals units, each at its step);
    C.k_twice is the Integer system output k_out; B.count feeds A.k_in back (no direct feedthrough: an
    Integer loop that gauss-seidel takes)."""
    names = ("A", "B", "C")
    text = ssd(
        [typed_connector("b", "input", "Boolean"), typed_connector("k", "input", "Integer"),
         typed_connector("x", "input", "Real", "m"), typed_connector("k_out", "output", "Integer")],
        [element(n, fmu, [], step) for n, step in zip(names, steps, strict=True)],
        [link(".b", "A.b_in"), link(".k", "B.k_in"), link(".x", "A.x_in"),
         link("A.b_not", "B.b_in"), link("A.x_out", "B.x_in"), link("B.b_not", "C.b_in"),
         link("B.k_twice", "C.k_in"), link("B.x_out", "C.x_in"), link("B.count", "A.k_in"),
         link("C.k_twice", ".k_out")],
    )
    path = folder / f"chain_{'_'.join(f'{s:g}' for s in steps)}.ssd"
    path.write_text(text, encoding="utf-8")
    return path


def system_file(folder: Path, name: str, body: str) -> Path:
    """A system file from a <ssd:System> body (cosim_systems' header and footer)."""
    path = folder / f"{name}.ssd"
    path.write_text(HEADER.format(name=name) + body + FOOTER, encoding="utf-8")
    return path


# -- the traced Signals FMU -----------------------------------------------------------------------------
TRACE_C = r"""/* kernel tests: each FMI call this FMU gets appends one line to the file $CFMU_TRACE: the
 * instance, the function, for fmi2DoStep t and h, for a set the value references and values (%.17g:
 * every bit). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

static void cfmu_trace(const char *fmt, ...)
{
    const char *path = getenv("CFMU_TRACE");
    FILE *file;
    va_list args;
    if (path == NULL || (file = fopen(path, "a")) == NULL) return;
    va_start(args, fmt);
    vfprintf(file, fmt, args);
    va_end(args);
    fputc('\n', file);
    fclose(file);
}

static void cfmu_trace_values(const char *who, const char *function, const unsigned int vr[], size_t nvr,
                              const double reals[], const int ints[])
{
    char line[4096];
    size_t used = (size_t)snprintf(line, sizeof line, "%s %s", who, function);
    for (size_t k = 0; k < nvr && used < sizeof line; k++)
        used += reals != NULL
                    ? (size_t)snprintf(line + used, sizeof line - used, " %u=%.17g", vr[k], reals[k])
                    : (size_t)snprintf(line + used, sizeof line - used, " %u=%d", vr[k], ints[k]);
    cfmu_trace("%s", line);
}

#define TRACE_NAME(x) ((x) != NULL && ((CfmuInstance *)(x))->name != NULL ? ((CfmuInstance *)(x))->name : "?")

"""
ENTRY = re.compile(r"^(?:fmi2Status|void|fmi2Component) (fmi2\w+)\(([^)]*)\)\n\{\n", re.MULTILINE)


def _trace_line(function: str, parameters: str) -> str:
    if function == "fmi2Instantiate":
        return f'cfmu_trace("%s {function}", instanceName);'
    component = re.match(r"\s*fmi2Component (\w+)", parameters)[1]
    who = f"TRACE_NAME({component})"
    if function == "fmi2DoStep":
        return f'cfmu_trace("%s {function} %.17g %.17g", {who}, t, h);'
    if function == "fmi2SetReal":
        return f'cfmu_trace_values({who}, "{function}", vr, nvr, value, NULL);'
    if function in ("fmi2SetInteger", "fmi2SetBoolean"):
        return f'cfmu_trace_values({who}, "{function}", vr, nvr, NULL, value);'
    return f'cfmu_trace("%s {function}", {who});'


def traced_common(folder: Path) -> Path:
    """cfmu.h and a cfmu.c whose every FMI function first writes its trace line, in `folder`/common."""
    common = folder / "common"
    common.mkdir(parents=True, exist_ok=True)
    shutil.copy(CFMU_DIR / "common" / "cfmu.h", common / "cfmu.h")
    code = (CFMU_DIR / "common" / "cfmu.c").read_text(encoding="utf-8")
    traced, count = ENTRY.subn(lambda m: m[0] + "    " + _trace_line(m[1], m[2]) + "\n", code)
    if count < 20:
        raise RuntimeError(f"cfmu.c: only {count} FMI functions found to trace")
    (common / "cfmu.c").write_text(TRACE_C + traced, encoding="utf-8")
    return common


@dataclass(frozen=True)
class TracedSpec(CFmuSpec):
    """A CFmuSpec compiled against the traced cfmu.c in `common`."""

    common: Path = Path()

    def source_paths(self) -> list[Path]:
        return [self.common / name for name in COMMON] + [self.folder / n for n in self.sources]


def build_traced_signals(folder: Path) -> Path:
    """SignalsTraced.fmu: the Signals model (tests/cosim_master/cfmu_signals) over the traced cfmu.c."""
    spec = TracedSpec(**{f.name: getattr(SIGNALS, f.name) for f in dataclasses.fields(SIGNALS)},
                      common=traced_common(folder))
    return build_c_fmu(dataclasses.replace(spec, name="SignalsTraced", platforms=("linux64",)), folder)


# -- in a supervised child ------------------------------------------------------------------------------
def supervised_run(path: str, out: str, kernel: str, stop_time: float, position_ref: float) -> int:
    """Run the clutch loop file `path` to `stop_time` with `kernel` (a constant reference), the CSV into
    `out`; the rows recorded."""
    with System.load(path) as system:
        return system.run(stop_time, inputs={"position_ref": position_ref}, out=out, kernel=kernel).rows
