"""The supervisor (`cosim.supervisor`): calls in a child process that may crash, exit or hang."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import supervised_calls as calls
from child_process import as_from_a_terminal

from cosim.errors import SimulationError, SystemFileError
from cosim.supervisor import ChildFailed, Supervisor, supervised

pytestmark = pytest.mark.one_kernel  # the supervisor alone: no master runs here


def test_a_call_returns_its_value_from_a_child_that_lives_for_many_calls():
    with Supervisor() as supervisor:
        assert supervisor.call(calls.add, 1.5, b=2.0) == 3.5
        child = supervisor.call(calls.pid)
        assert child != os.getpid()
        assert supervisor.call(calls.pid) == child  # the same child
        assert supervisor.started == 1


def test_the_functions_exception_comes_back_with_its_type_text_and_attributes():
    with Supervisor() as supervisor, pytest.raises(SystemFileError) as caught:
        supervisor.call(calls.refuse, "loop.ssd")
    assert str(caught.value) == "loop.ssd:7: <Component>: no such unit"
    assert (caught.value.path, caught.value.element, caught.value.line) == ("loop.ssd", "Component", 7)


def test_warnings_in_the_child_are_shown_here():
    with pytest.warns(UserWarning, match="a system file's note"):
        assert supervised(calls.warn_then_add, 1, 2) == 3


@pytest.mark.parametrize(("how", "kind", "reason"), [
    ("segv", "crash", "the process crashed (SIGSEGV)"),
    ("abort", "crash", "the process crashed (SIGABRT)"),
    ("exit0", "exit", "the process exited with status 0 without finishing the run"),
    ("exit3", "exit", "the process exited with status 3 without finishing the run"),
])
def test_a_crash_or_an_exit_is_one_line_naming_the_unit_the_call_and_the_time(how, kind, reason):
    with pytest.raises(ChildFailed) as caught:
        supervised(calls.die, how)
    assert str(caught.value) == f"unit 'Plant': fmi2DoStep at t = 0.25 s: {reason}"
    assert caught.value.kind == kind and isinstance(caught.value, SimulationError)  # exit status 1
    assert (caught.value.unit, caught.value.function, caught.value.time) == ("Plant", "fmi2DoStep", 0.25)


def test_a_hang_past_the_timeout_is_killed_and_named():
    start = time.monotonic()
    with pytest.raises(ChildFailed, match=r"^unit 'Controller': fmi2Instantiate: no result within the "
                                          r"timeout of 0.5 s \(hung\)$") as caught:
        supervised(calls.die, "hang", "Controller", "fmi2Instantiate", None, timeout=0.5)
    assert caught.value.kind == "timeout" and time.monotonic() - start < 30


def test_a_death_before_any_fmu_call_says_so():
    with pytest.raises(ChildFailed, match=r"^the process crashed \(SIGSEGV\) \(before any FMU call\)$"):
        supervised(calls.die, "segv", "")


def test_after_a_failure_the_next_call_gets_a_fresh_child_and_the_old_folder_is_gone():
    with Supervisor() as supervisor:
        first = Path(supervisor.call(calls.temp_root))
        assert first.is_dir() and first.name.startswith("cosim-run-")
        with pytest.raises(ChildFailed):
            supervisor.call(calls.die, "segv")
        assert not first.exists()
        second = Path(supervisor.call(calls.temp_root))
        assert second != first and supervisor.started == 2
    assert not second.exists()  # closing removes it too


@pytest.mark.parametrize("how", ["segv", "exit0"])
def test_a_streamed_table_is_kept_to_its_last_full_row_and_marked_incomplete(tmp_path, how):
    out = tmp_path / "run.csv"
    with pytest.raises(ChildFailed) as caught:
        supervised(calls.stream_then_die, str(out), 120, how, outputs=[out])
    lines = out.read_text().splitlines()
    assert lines[0] == "time,x" and lines[-1] != "0.123,4"
    assert all(len(line.split(",")) == 2 for line in lines)  # complete rows only
    assert 51 <= len(lines) - 1 <= 120  # at most the rows since the last flush lost
    assert lines[1:] == [f"{k * 1e-3!r},{k * 0.5!r}" for k in range(len(lines) - 1)]
    assert not (tmp_path / "run.csv.partial").exists()
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["status"] == "incomplete" and info["error"] == str(caught.value)
    assert "fmi2DoStep at t = 0.12 s" in info["error"]


def test_a_table_closed_normally_says_complete(tmp_path):
    from cosim.results import Column, write_table

    write_table(tmp_path / "t.csv", [Column("a")], [(1,), (2,)])
    assert json.loads((tmp_path / "t.json").read_text())["status"] == "complete"


def test_a_bad_timeout_is_refused():
    with pytest.raises(Exception, match="timeout 0 s: give a positive number of seconds"):
        Supervisor(timeout=0)


SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    import supervised_calls as calls
    from cosim.supervisor import supervised
    print("ready", flush=True)
    try:
        supervised(calls.die, "hang")
    except Exception as exc:
        print(f"error: {{exc}}", file=sys.stderr)
        sys.exit(1)
""")


@pytest.mark.parametrize(("signal_name", "reason"), [("SIGINT", "interrupted (Ctrl-C)"),
                                                      ("SIGTERM", "terminated (SIGTERM)")])
def test_ctrl_c_or_sigterm_in_the_parent_kills_the_child_and_names_its_place(tmp_path, signal_name, reason):
    import signal

    env = {**os.environ, "TMPDIR": str(tmp_path)}
    script = SCRIPT.format(tests=str(Path(__file__).resolve().parents[1]))
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env, preexec_fn=as_from_a_terminal)
    assert parent.stdout.readline().strip() == "ready"
    time.sleep(1.0)  # the child is up and hanging
    parent.send_signal(getattr(signal, signal_name))
    _, err = parent.communicate(timeout=60)
    assert parent.returncode == 1
    assert err.strip() == f"error: unit 'Plant': fmi2DoStep at t = 0.25 s: {reason}"
    assert list(tmp_path.iterdir()) == []  # the child's folder is gone


THREADED = textwrap.dedent("""
    import os, sys, threading, time
    sys.path.insert(0, {tests!r})
    import supervised_calls as calls
    from cosim.supervisor import ChildFailed, Supervisor

    if __name__ == "__main__":
        threading.Thread(target=time.sleep, args=(60,), daemon=True).start()  # no fork now
        os.chdir({cwd!r})
        os.environ["SUPERVISED_TEST"] = "here"
        with Supervisor() as supervisor:
            print(supervisor.call(os.getcwd), supervisor.call(os.getenv, "SUPERVISED_TEST"))
            try:
                supervisor.call(calls.die, "abort")
            except ChildFailed as exc:
                print(exc)
            print(supervisor.call(calls.add, 2, 3), supervisor.started)
""")


@pytest.mark.parametrize("tmpdir_length", [0, 100])
def test_a_process_with_threads_gets_a_forkserver_child_with_its_folder_and_environment(tmp_path,
                                                                                        tmpdir_length):
    """A Dask worker has threads, so its child is not forked: each call still runs in the caller's
    working folder and environment, and a crash is the same one line. Under a TMPDIR of 100
    characters the forkserver cannot bind its socket (AF_UNIX paths: 108 bytes): the child is spawned."""
    script = tmp_path / "threaded.py"
    script.write_text(THREADED.format(tests=str(Path(__file__).resolve().parents[1]), cwd=str(tmp_path)))
    env = dict(os.environ)
    if tmpdir_length:
        long = tmp_path / ("t" * max(1, tmpdir_length - len(str(tmp_path)) - 1))
        long.mkdir()
        env["TMPDIR"] = str(long)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                          check=False, env=env)
    assert done.returncode == 0, done.stderr
    crash = "unit 'Plant': fmi2DoStep at t = 0.25 s: the process crashed (SIGABRT)"
    assert done.stdout.splitlines() == [f"{tmp_path} here", crash, "5 2"]
