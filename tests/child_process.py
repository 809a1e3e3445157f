"""Run a function of a test-host module in a child Python that leaves with os._exit.

A third-party host (libcosim, Ecos with its TBB threads) or an FMU that crashes or aborts, even at
exit, then ends only the child; its failure is raised here with the tail of its stderr. The module
must end with `serve_child(globals())` under `if __name__ == "__main__":`.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any


def run_isolated(module_file: str, label: str, function: str, *args: object) -> Any:
    """`function(*args)` of the module at `module_file`, computed in a child process."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.pickle"
        done = subprocess.run([sys.executable, module_file, function, str(out)], input=pickle.dumps(args),
                              capture_output=True, timeout=600, check=False)
        if not out.exists():
            tail = done.stderr.decode(errors="replace")[-2000:]
            raise RuntimeError(f"{label} child failed (exit {done.returncode}): {tail}")
        ok, value = pickle.loads(out.read_bytes())
    if not ok:
        raise RuntimeError(value)
    return value


def serve_child(namespace: dict) -> None:
    """The child's side: arguments pickled on stdin, (ok, result or error text) to the file argv[2]."""
    try:
        outcome: tuple[bool, object] = (True, namespace[sys.argv[1]](*pickle.load(sys.stdin.buffer)))
    except Exception as exc:  # reported by the parent
        outcome = (False, f"{type(exc).__name__}: {exc}")
    Path(sys.argv[2]).write_bytes(pickle.dumps(outcome))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def as_from_a_terminal() -> None:
    """A Popen `preexec_fn`: SIGINT back to its default in the child, as a shell with job control
    starts a command. A test runner started in the background by a script (`cmd &`, nohup) ignores
    SIGINT, every child inherits that, and Python then installs no Ctrl-C handler: a test of what
    Ctrl-C does must not depend on how the runner was started."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
