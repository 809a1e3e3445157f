"""When wine cannot run the win64 tests, pytest's summary says so: a test marked `hosts("wine")` is
SKIPPED with the reason and the install command, and with CLUTCH_FMU_REQUIRE_HOSTS=1 (as in .ci/run)
it fails (an ERROR in its setup) with that reason instead. Proved on a real pytest run (a child
process with the project's tests/conftest.py as its plugin) of a one-test file, with wine made
unavailable for real in two ways: CLUTCH_FMU_WINE (tests/win64_tools.py) naming a loader that does not
exist, and the real wine with its prefix (under XDG_CACHE_HOME) a plain file, so that wine itself
refuses to start."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from win64_tools import WINE_INSTALL, WINE_VARIABLE, wine_command

from conftest import REQUIRE_HOSTS

TESTS = Path(__file__).resolve().parents[1]
PROBE = '''import pytest


@pytest.mark.hosts("wine")
def test_needs_wine():
    raise AssertionError("ran although wine cannot start")
'''
INI = "[pytest]\nmarkers =\n    hosts(*names): needs these hosts\n"

pytestmark = pytest.mark.slow


def run_probe(tmp_path: Path, env: dict[str, str], require: bool) -> subprocess.CompletedProcess:
    """pytest -ra on the probe file in a child, with tests/conftest.py as a plugin and `env` added."""
    folder = tmp_path / ("require" if require else "plain")
    folder.mkdir()
    (folder / "probe_wine.py").write_text(PROBE)
    (folder / "pytest.ini").write_text(INI)
    child_env = {k: v for k, v in os.environ.items() if k not in (REQUIRE_HOSTS, WINE_VARIABLE)}
    child_env.update(env, PYTHONPATH=str(TESTS), COLUMNS="1000")  # summary lines not cut at 80
    if require:
        child_env[REQUIRE_HOSTS] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "conftest", "-ra", "--strict-markers",
                           "-p", "no:cacheprovider", f"--basetemp={folder / 'bt'}", "probe_wine.py"],
                          cwd=folder, env=child_env, capture_output=True, text=True, timeout=600)


def assert_summary_names(tmp_path: Path, env: dict[str, str], reason: str) -> None:
    """Without REQUIRE_HOSTS: one SKIPPED line with `reason`; with it: the test errs in its setup on
    `reason` (pytest.fail before the fixtures: an ERROR line, exit status 1)."""
    plain = run_probe(tmp_path, env, require=False)
    assert plain.returncode == 0, plain.stdout + plain.stderr
    skipped = [line for line in plain.stdout.splitlines() if line.startswith("SKIPPED [1] probe_wine.py")]
    assert len(skipped) == 1 and reason in skipped[0], plain.stdout
    assert f"(or {REQUIRE_HOSTS}=1 to fail)" in skipped[0] and "1 skipped" in plain.stdout
    required = run_probe(tmp_path, env, require=True)
    assert required.returncode == 1, required.stdout + required.stderr
    failed = [line for line in required.stdout.splitlines()
              if line.startswith("ERROR probe_wine.py::test_needs_wine - Failed: ")]
    assert len(failed) == 1 and reason in failed[0], required.stdout
    assert f"({REQUIRE_HOSTS}=1: every host must load)" in failed[0] and "ran although" not in required.stdout


def test_a_wine_that_is_not_there_is_named_in_the_summary(tmp_path):
    missing = tmp_path / "no-such-wine" / "wine64"
    assert_summary_names(tmp_path, {WINE_VARIABLE: str(missing)},
                         f"{WINE_VARIABLE}={missing} is not an executable wine64: {WINE_INSTALL}")


@pytest.mark.hosts("wine")
def test_a_wine_that_cannot_start_is_named_in_the_summary(tmp_path):
    """The real wine, its prefix a file: wine exits at once ("cannot use directory ...")."""
    cache = tmp_path / "cache"
    (cache / "clutch-fmu").mkdir(parents=True)
    (cache / "clutch-fmu" / "wine64").write_text("not a wine prefix\n")
    wine = wine_command()
    assert wine is not None
    assert_summary_names(tmp_path, {"XDG_CACHE_HOME": str(cache), WINE_VARIABLE: wine},
                         f"{wine} cannot start on this machine (exit ")
