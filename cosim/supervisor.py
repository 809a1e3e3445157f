"""Co-simulations in a supervised child process: a crashing, exiting or hanging FMU never takes the
caller with it, never passes for a success, and loses nothing computed.

    with Supervisor(timeout=30.0) as supervisor:        # one child that lives for many calls
        value = supervisor.call(function, *args, outputs=[csv_path], **kwargs)
    value = supervised(function, *args, timeout=None, outputs=(), **kwargs)   # one call, a fresh child

`function` (module level, pickled by reference) runs in the child with its arguments; its return
value comes back pickled, an exception it raises is raised again here (same type, same text and
attributes). The child sends warnings as they happen (shown here by `warnings`) and the lines the
function gives `tell` (printed on this process's stderr), then its explicit completion message.
Anything else ends the call in `ChildFailed` (a `SimulationError`: exit status 1), one line naming
the unit, the FMI call and the simulated time the child was in (its progress record,
`cosim.master.progress`) and why:

- a crash: the child died of a signal (SIGSEGV, SIGABRT, SIGBUS...);
- an exit without the completion message, status 0 included (an FMU that calls `exit`);
- a hang: no completion within `timeout` wall seconds of the call (the child is killed);
- Ctrl-C or SIGTERM here (the child ignores SIGINT: the terminal's Ctrl-C is this process's to
  handle; it is killed).

Then each path in `outputs` (a table the function streams with `cosim.results.TableWriter`) is
finished (`cosim.results.finish_incomplete`: trimmed to its last full row, renamed, marked
"incomplete" with the line), the child's temporary folder (its extracted FMUs, its progress file)
is removed, and the next call starts a new child. A failure that the function itself reports (an
FMU status fmi2Error: `SimulationError`) leaves the child alive for the next call.

The child is forked when this process has one thread (fast: it inherits the imported modules),
else started by multiprocessing's forkserver (a worker of a Dask cluster has threads), or spawned
where there is no fork (Windows) or the forkserver cannot start (its AF_UNIX socket under a TMPDIR
longer than about 75 characters); each call takes this process's working folder, environment and
import path with it. On Linux the child dies with its parent (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import multiprocessing
import multiprocessing.connection
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .errors import CosimError, SimulationError
from .master import progress
from .results import finish_incomplete

CRASH, EXIT, TIMEOUT, INTERRUPT = "crash", "exit", "timeout", "interrupt"


class ChildFailed(SimulationError):
    """The supervised child crashed, exited, hung or was interrupted: `unit`, `function` (the FMI call),
    `time` [s] (None: before the first communication point) where it was, `reason` in words, `kind`
    one of crash, exit, timeout, interrupt."""

    def __init__(self, unit: str, function: str, time: float | None, reason: str, kind: str):
        if unit:
            at = f" at t = {time:.9g} s" if time is not None else ""
            text = f"unit '{unit}': {function}{at}: {reason}"
        else:
            text = f"{reason} (before any FMU call)"
        CosimError.__init__(self, text)
        self.unit, self.function, self.time, self.reason, self.kind = unit, function, time, reason, kind
        self.status = kind

    def __reduce__(self):
        return (ChildFailed, (self.unit, self.function, self.time, self.reason, self.kind))


class _Terminated(BaseException):
    """SIGTERM arrived while waiting for the child."""


def signal_reason(returncode: int) -> str:
    """A child's end in words: `the process crashed (SIGSEGV)` or `the process exited with status 3`."""
    if returncode < 0:
        try:
            return f"the process crashed ({signal.Signals(-returncode).name})"
        except ValueError:
            return f"the process was killed by signal {-returncode}"
    return f"the process exited with status {returncode} without finishing the run"


# -- the child ------------------------------------------------------------------------------------------
_channel = None  # in a supervised child: the pipe to the parent


def tell(line: str) -> None:
    """A line for the user's stderr: sent to the supervising parent from a child, else printed."""
    if _channel is not None:
        _channel.send(("stderr", line))
    else:
        print(line, file=sys.stderr, flush=True)


def _die_with_parent() -> None:
    """Linux: the kernel sends SIGKILL to this process when its parent dies (no orphan left hanging)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1


def _portable(exc: BaseException) -> tuple:
    """An exception as (class, text, attributes) that pickles and rebuilds whatever its __init__
    takes; a class that cannot be pickled by reference becomes a RuntimeError of the same text."""
    state = {}
    for key, value in vars(exc).items():
        try:
            pickle.dumps(value)
        except Exception:  # noqa: BLE001, S112 - an attribute that does not pickle stays behind
            continue
        state[key] = value
    kind: type = type(exc)
    try:
        pickle.dumps(kind)
    except Exception:  # noqa: BLE001 - a local class
        kind = RuntimeError
    return kind, str(exc), state


def _rebuild(kind: type, text: str, state: dict) -> BaseException:
    exc = kind.__new__(kind)
    BaseException.__init__(exc, text)
    exc.__dict__.update(state)
    return exc


def _child(conn, workdir: str, progress_path: str) -> None:
    """The child's loop: receive (function, args, kwargs), send ("done", value) or ("raised", ...);
    None or a closed pipe ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    faulthandler.disable()  # a crash is the parent's one line, not a Python traceback on stderr
    if hasattr(signal, "SIGTERM"):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    os.environ["TMPDIR"] = tempfile.tempdir = workdir
    progress.install(progress.Progress(Path(progress_path)))
    global _channel
    _channel = conn

    def forward(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ARG001
        with contextlib.suppress(Exception):
            conn.send(("warning", (category if _pickles(category) else UserWarning, str(message))))

    warnings.showwarning = forward
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        function, args, kwargs, (cwd, environ, path) = message
        try:
            _adopt(cwd, environ, path, workdir)
            value = function(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the parent
            reply = ("raised", _portable(exc))
        else:
            reply = ("done", value)
        try:
            conn.send(reply)
        except Exception as exc:  # noqa: BLE001 - a value that does not pickle
            conn.send(("raised", (RuntimeError, f"the result of {function.__name__} cannot be sent "
                                                f"back: {exc}", {})))


def _adopt(cwd: str, environ: dict[str, str], path: list[str], workdir: str) -> None:
    """Take the parent's working folder, environment and import path of this call (a forkserver or
    spawned child has its own), the temporary folder staying the child's."""
    if os.getcwd() != cwd:
        os.chdir(cwd)
    if os.environ != environ:
        os.environ.clear()
        os.environ.update(environ)
    os.environ["TMPDIR"] = workdir
    if sys.path != path:
        sys.path[:] = path


def _pickles(value: object) -> bool:
    try:
        pickle.dumps(value)
    except Exception:  # noqa: BLE001
        return False
    return True


_FORKSERVER_FAILED: list[bool] = []  # the forkserver could not start in this process: spawn instead


def _context():
    """fork when this process has one thread, else forkserver (unless it failed here), else spawn
    (module docstring)."""
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    if "forkserver" in methods and not _FORKSERVER_FAILED:
        return multiprocessing.get_context("forkserver")
    return multiprocessing.get_context("spawn")


def _launch(context, workdir: Path, progress_path: Path):
    """A started child of `context` and the parent's end of its pipe."""
    parent_end, child_end = context.Pipe()
    process = context.Process(target=_child, args=(child_end, str(workdir), str(progress_path)),
                              name="cosim-supervised", daemon=True)
    try:
        process.start()
    except BaseException:
        parent_end.close()
        raise
    finally:
        child_end.close()
    return process, parent_end


# -- the parent -----------------------------------------------------------------------------------------
class Supervisor:
    """A child process that runs calls (`call`); `timeout` [s] per call (None: no limit). Close it
    (or use `with`): the child ends, its temporary folder goes."""

    def __init__(self, timeout: float | None = None):
        if timeout is not None and not timeout > 0:
            raise CosimError(f"timeout {timeout!r} s: give a positive number of seconds")
        self.timeout = timeout
        self._process = None
        self._conn = None
        self._workdir: Path | None = None
        self.started = 0  # children started so far

    # -- the child's life --
    def _start(self) -> None:
        self._workdir = Path(tempfile.mkdtemp(prefix="cosim-run-"))
        progress_path = self._workdir / "progress"
        progress.Progress(progress_path).close()  # the file exists before the child writes it
        context = _context()
        try:
            self._process, self._conn = _launch(context, self._workdir, progress_path)
        except OSError:  # a forkserver that cannot start (AF_UNIX path too long under a long TMPDIR)
            if context.get_start_method() != "forkserver":
                raise
            _FORKSERVER_FAILED.append(True)
            self._process, self._conn = _launch(multiprocessing.get_context("spawn"), self._workdir,
                                                progress_path)
        self.started += 1

    def _stop(self, kill: bool) -> None:
        """End the child (asked to leave, or killed) and remove its folder."""
        process, conn, self._process, self._conn = self._process, self._conn, None, None
        if process is not None:
            if not kill and process.is_alive():
                with contextlib.suppress(OSError, ValueError):
                    conn.send(None)
                process.join(5.0)
            if process.is_alive():
                process.kill()
            process.join()
            with contextlib.suppress(ValueError, AttributeError):
                process.close()
        if conn is not None:
            conn.close()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    def close(self) -> None:
        self._stop(kill=False)

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc) -> None:
        self._stop(kill=exc[0] is not None)

    # -- one call --
    def call(self, function: Callable[..., Any], *args, outputs: Iterable[str | Path] = (), **kwargs) -> Any:
        """`function(*args, **kwargs)` in the child; its value, or its exception raised again here, or
        `ChildFailed` (module docstring). `outputs`: the tables it streams, finished if it fails."""
        outputs = list(outputs)
        if self._process is None:
            self._start()
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        with _sigterm_raises():
            try:
                self._conn.send((function, args, kwargs, (os.getcwd(), dict(os.environ), list(sys.path))))
                return self._wait(deadline, outputs)
            except (KeyboardInterrupt, _Terminated) as exc:
                what = ("interrupted (Ctrl-C)" if isinstance(exc, KeyboardInterrupt)
                        else "terminated (SIGTERM)")
                raise self._failed(INTERRUPT, what, outputs) from None
            except (BrokenPipeError, ConnectionResetError):
                raise self._failed(EXIT, signal_reason(self._exitcode()), outputs) from None

    def _wait(self, deadline: float | None, outputs: list) -> Any:
        conn, process = self._conn, self._process
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready = multiprocessing.connection.wait([conn, process.sentinel], remaining)
            if conn in ready or conn.poll():
                try:
                    kind, payload = conn.recv()
                except (EOFError, OSError):  # the child went without its completion message
                    raise self._failed(*self._ended(), outputs) from None
                if kind == "warning":
                    category, text = payload
                    warnings.warn(text, category, stacklevel=2)
                    continue
                if kind == "stderr":
                    print(payload, file=sys.stderr, flush=True)
                    continue
                if kind == "done":
                    return payload
                raise _rebuild(*payload)
            if process.sentinel in ready:
                raise self._failed(*self._ended(), outputs)
            if not ready:
                raise self._failed(TIMEOUT, f"no result within the timeout of {self.timeout:g} s (hung)",
                                   outputs)

    def _exitcode(self) -> int:
        process = self._process
        process.join(5.0)
        code = process.exitcode
        return code if code is not None else -getattr(signal, "SIGKILL", 9)

    def _ended(self) -> tuple[str, str]:
        code = self._exitcode()
        return (CRASH if code < 0 else EXIT), signal_reason(code)

    def _failed(self, kind: str, reason: str, outputs: list) -> ChildFailed:
        """Kill the child, read where it was, finish the outputs, remove its folder: the error."""
        workdir = self._workdir
        if self._process is not None and self._process.is_alive():
            self._process.kill()
            self._process.join()
        where = progress.Progress.read(workdir / "progress") if workdir is not None else progress.Where()
        error = ChildFailed(where.unit, where.call, where.time, reason, kind)
        for path in outputs:
            finish_incomplete(path, str(error))
        self._stop(kill=True)
        return error


def supervised(function: Callable[..., Any], *args, timeout: float | None = None,
               outputs: Iterable[str | Path] = (), **kwargs) -> Any:
    """One call in a fresh supervised child (`Supervisor.call`)."""
    with Supervisor(timeout) as supervisor:
        return supervisor.call(function, *args, outputs=outputs, **kwargs)


def call_in(supervisor: Supervisor | None, function: Callable[..., Any], *args,
            outputs: Iterable[str | Path] = (), **kwargs) -> Any:
    """`function` in the supervisor's child, or in this process when `supervisor` is None."""
    if supervisor is None:
        return function(*args, **kwargs)
    return supervisor.call(function, *args, outputs=outputs, **kwargs)


@contextlib.contextmanager
def _sigterm_raises():
    """While waiting in the main thread, SIGTERM raises `_Terminated` (so the child is killed and the
    outputs finished); elsewhere nothing changes."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGTERM"):
        yield
        return

    def terminated(signum, frame) -> None:  # noqa: ARG001
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
