"""Build the fault corpus: tests/fault_corpus/fault_plant.c on the cfmu layer, one FMU per fault.

Every FMU has the interface of the project's ClutchActuator (u; position, velocity, current;
position_start, current_start) plus `fault_time` [s] (default `FAULT_TIME`): it stands in for the clutch
loop's Plant without a map, and as ClutchActuator.fmu in a --fmus folder. Each is the same C file
with its own `FAULT_KIND` defined first, compiled by the project's own helper
(`clutch_fmu.c_fmus.build.build_c_fmu`: its gcc flags, modelDescription.xml from the `Variable` list)
against a copy of cfmu.c patched so that a model step may also end in fmi2Discard or fmi2Fatal (cfmu.c
itself knows only fmi2Error for a failed step), and that any call after fmi2Fatal aborts the process.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from clutch_fmu.c_fmus.build import CFMU_DIR, COMMON, CFmuSpec, build_c_fmu
from clutch_fmu.fmi_export.variables import Variable

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "fault_plant.c"
FAULT_TIME = 0.3  # s: the default trigger; the rows before it exist
SLOW_SECONDS = 0.2  # s slept by each slow step
SLOW_STEPS = 3  # slow steps from the trigger on, then it behaves

# cfmu.c's text -> the corpus' (each exactly once in cfmu.c): a model step that returns 2 makes fmi2DoStep
# return fmi2Discard, 3 fmi2Fatal; after fmi2Fatal any further call (one that checks its phase, or
# fmi2FreeInstance) aborts the process, so a master that calls the FMU again (FMI 2.0 section 2.1.3: after
# fmi2Fatal "it is not possible to call any other function for any of the FMU instances") crashes
CFMU_PATCHES = (
    ("    if (cfmu_model_step(c, t, h) != 0) {\n",
     "    const int model_status = cfmu_model_step(c, t, h);\n"
     "    if (model_status == 2) return fmi2Discard; /* fault corpus: the model discards the step */\n"
     "    if (model_status == 3) { /* fault corpus: the model is broken for good */\n"
     "        c->phase = CFMU_ERROR;\n"
     "        fault_fatal = 1;\n"
     "        return fmi2Fatal;\n"
     "    }\n"
     "    if (model_status != 0) {\n"),
    ("static int allowed(CfmuInstance *c, const char *function, unsigned phases)\n{\n",
     "static int fault_fatal = 0; /* fault corpus: fmi2DoStep returned fmi2Fatal */\n\n"
     "static int allowed(CfmuInstance *c, const char *function, unsigned phases)\n{\n"
     "    if (fault_fatal) abort(); /* fault corpus: a call after fmi2Fatal */\n"),
    ("void fmi2FreeInstance(fmi2Component component)\n{\n",
     "void fmi2FreeInstance(fmi2Component component)\n{\n"
     "    if (fault_fatal) abort(); /* fault corpus: a call after fmi2Fatal */\n"),
)


@dataclass(frozen=True)
class Fault:
    """One corpus FMU: its name (file and model identifier), the C `FAULT_KIND` and what it does."""

    name: str
    kind: str
    what: str


FAULTS = {f.name: f for f in (
    Fault("Healthy", "FAULT_NONE", "behaves: the corpus' control"),
    Fault("ExitZero", "FAULT_EXIT0", "exit(0) inside fmi2DoStep"),
    Fault("ExitThree", "FAULT_EXIT3", "exit(3) inside fmi2DoStep"),
    Fault("Abort", "FAULT_ABORT", "abort() inside fmi2DoStep (SIGABRT)"),
    Fault("Segfault", "FAULT_SEGV", "writes through a null pointer inside fmi2DoStep (SIGSEGV)"),
    Fault("EndlessLoop", "FAULT_HANG", "never returns from fmi2DoStep"),
    Fault("NaNOutput", "FAULT_NAN", "fmi2DoStep returns fmi2OK, then the output current is NaN"),
    Fault("Discard", "FAULT_DISCARD", "fmi2DoStep returns fmi2Discard"),
    Fault("Fatal", "FAULT_FATAL", "fmi2DoStep returns fmi2Fatal"),
    Fault("SlowStep", "FAULT_SLOW",
          f"the first {SLOW_STEPS} steps sleep {SLOW_SECONDS} s each, then it behaves"),
)}


def fault_variables(fault: Fault) -> list[Variable]:
    """The interface: ClutchActuator's names and SI units, `fault_time`, and for SlowStep its sleep."""
    out = [
        Variable("u", "input", "duty ratio, clipped to [-1, 1]", "1", start=0.0),
        Variable("position", "output", "release-bearing position", "m", depends=(),
                 initial_depends=("position_start",)),
        Variable("velocity", "output", "release-bearing speed", "m/s", depends=(), initial_depends=()),
        Variable("current", "output", "motor current", "A", depends=(), initial_depends=("current_start",)),
        Variable("position_start", "parameter", "initial position", "m", start=0.0),
        Variable("current_start", "parameter", "initial current", "A", start=0.0),
        Variable("fault_time", "parameter", f"from this time on: {fault.what}", "s", start=FAULT_TIME),
    ]
    if fault.kind == "FAULT_SLOW":
        out += [
            Variable("slow_seconds", "parameter", "wall time each slow step sleeps", "s", start=SLOW_SECONDS,
                     min=0.0),
            Variable("slow_steps", "parameter", "how many steps from fault_time on are slow", None,
                     type="Integer", start=SLOW_STEPS, min=0),
        ]
    return out


class FaultSpec(CFmuSpec):
    """A CFmuSpec whose cfmu.c/cfmu.h come from `common` (the patched copy)."""

    def __init__(self, fault: Fault, source_dir: Path, common: Path):
        super().__init__(fault.name, f"fault corpus: the clutch plant that, from fault_time on, {fault.what}",
                         ("fault_plant.c",), lambda: fault_variables(fault), source_dir=source_dir,
                         platforms=("linux64",))  # POSIX faults (nanosleep, signals): no win64 build
        object.__setattr__(self, "common", common)

    def source_paths(self) -> list[Path]:
        return [self.common / name for name in COMMON] + [self.folder / n for n in self.sources]


def patched_common(folder: Path) -> Path:
    """cfmu.h and cfmu.c (patched: `CFMU_PATCHES`) in `folder`/common."""
    common = folder / "common"
    common.mkdir(parents=True, exist_ok=True)
    shutil.copy(CFMU_DIR / "common" / "cfmu.h", common / "cfmu.h")
    source = CFMU_DIR / "common" / "cfmu.c"
    code = source.read_text(encoding="utf-8")
    for old, new in CFMU_PATCHES:
        if code.count(old) != 1:
            raise RuntimeError(f"{source}: {old.strip()!r} occurs {code.count(old)} times, not once")
        code = code.replace(old, new)
    (common / "cfmu.c").write_text(code, encoding="utf-8")
    return common


def build_fault(fault: Fault, folder: Path, common: Path) -> Path:
    """`folder`/<name>.fmu: fault_plant.c with `#define FAULT_KIND <kind>` first, on `common`'s cfmu."""
    source_dir = folder / f"{fault.name}-src"
    source_dir.mkdir(parents=True, exist_ok=True)
    (source_dir / "fault_plant.c").write_text(f"#define FAULT_KIND {fault.kind}\n"
                                              + SOURCE.read_text(encoding="utf-8"), encoding="utf-8")
    return build_c_fmu(FaultSpec(fault, source_dir, common), folder)
