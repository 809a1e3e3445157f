"""cosim.conformance.child: the one way the checker, the host comparison and the cross-check run a child
Python; a crash and a hang of the child are outcomes, not exceptions."""

from __future__ import annotations

from pathlib import Path

import cosim
from cosim.conformance.child import exit_reason, run_module, stderr_summary


def module(tmp_path: Path, name: str, code: str) -> str:
    (tmp_path / f"{name}.py").write_text(code)
    return name


def test_the_child_imports_this_cosim_and_reports_its_output(tmp_path):
    name = module(tmp_path, "where", "import sys, cosim\nprint(cosim.__file__)\nprint(sys.stdin.read())\n"
                                      "sys.stderr.write('caf\\xe9')\nsys.exit(3)\n")
    run = run_module(name, [], 60, stdin=b"from stdin", cwd=tmp_path)
    assert run.returncode == 3 and run.stderr == "caf\u00e9"
    assert run.stdout.splitlines() == [cosim.__file__, "from stdin"]
    assert exit_reason(run.returncode, 60) == "the host process exited with status 3"


def test_a_crash_is_an_outcome_with_faulthandlers_words(tmp_path):
    name = module(tmp_path, "crash", "import ctypes\n\ndef boom():\n    ctypes.string_at(0)\n\nboom()\n")
    run = run_module(name, [], 60, cwd=tmp_path)
    assert run.returncode == -11
    assert exit_reason(run.returncode, 60) == "the host process crashed (SIGSEGV)"
    summary = stderr_summary(run.stderr)
    assert summary.startswith("Fatal Python error: Segmentation fault; in ") and "crash.py" in summary


def test_a_hang_is_killed_at_the_timeout_and_keeps_what_it_wrote(tmp_path):
    name = module(tmp_path, "hang", "import sys, time\nprint('started', flush=True)\ntime.sleep(60)\n")
    run = run_module(name, [], 2.0, cwd=tmp_path)
    assert run.returncode is None and run.stdout == "started\n"
    assert exit_reason(None, 2.0) == "the FMU hung: no result within 2 s"
