"""The suite's way to run ``python <script> <args>``: forked from a server that has imported torch, tensordict,
torchrl, Hydra and boxpush once, instead of a fresh interpreter that spends 3 s of CPU importing them each
time (docs/benchmarks.md, "The test suite").

Each run is still its own process, started as the script's ``__main__`` with its own ``sys.argv``, working
folder, standard streams and exit status, so signals, exit codes and a crash stay the child's. What a
fresh interpreter would do differently is read environment variables at import time: a run whose environment
differs from the server's (a test's ``env=``, or a changed ``os.environ``; pytest's per-test marker aside) therefore
gets a fresh interpreter,
as does every run when ``BOXPUSH_TESTS_FORK=0``. The server holds no threads of its own and runs no torch
operation, so nothing is half-held when it forks.

    python tests/script_server.py      # the server: one JSON request per line on stdin, replies on stdout
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

DISABLE_ENV = "BOXPUSH_TESTS_FORK"  # "0": every run in a fresh interpreter, as a user starts it
PER_TEST = {"PYTEST_CURRENT_TEST"}  # set by pytest for each test; read by nothing at import time
# what the scripts import before their work starts (train.py, evaluate.py, design.py); the rest is quick
PRELOAD = ("torch", "tensordict", "torchrl", "hydra", "omegaconf", "pymunk", "boxpush.training.entry",
           "boxpush.training.trainer")  # fmt: skip


def serve() -> None:
    """Fork one child per request; reply ``{"pid": …}`` once it runs and ``{"returncode": …}`` when it ends.
    A child leaves this function only through its script's exit (``SystemExit`` or an exception), so the
    interpreter shuts down as after ``python <script>``: threads joined, ``atexit`` run, streams flushed."""
    import importlib
    import runpy

    for name in PRELOAD:
        importlib.import_module(name)
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # a stray print of the server's goes to its stderr, not into the replies
    for line in sys.stdin:
        request = json.loads(line)
        sys.stdout.flush(), sys.stderr.flush()  # nothing buffered may be written twice, by the child too
        pid = os.fork()
        if pid == 0:
            replies.close()
            for fd, path, mode in ((0, os.devnull, os.O_RDONLY), (1, request["stdout"], os.O_WRONLY),
                                   (2, request["stderr"], os.O_WRONLY)):  # fmt: skip
                opened = os.open(path, mode)
                os.dup2(opened, fd)
                os.close(opened)
            os.environ.clear()
            os.environ.update(request["env"])
            os.chdir(request["cwd"])
            argv = request["argv"]
            if argv[0] == "-m":  # python -m <module>: sys.path[0] is the working folder, sys.argv[0] the file
                sys.argv, sys.path[0] = argv[1:], os.getcwd()
                runpy.run_module(argv[1], run_name="__main__", alter_sys=True)
            else:  # python <script>: sys.path[0] is the script's folder
                sys.argv, sys.path[0] = list(argv), os.path.dirname(os.path.realpath(argv[0]))
                runpy.run_path(argv[0], run_name="__main__")
            raise SystemExit(0)
        print(json.dumps({"pid": pid}), file=replies)
        _, status = os.waitpid(pid, 0)
        print(json.dumps({"returncode": os.waitstatus_to_exitcode(status)}), file=replies)


class ScriptServer:
    """The client: one server per test process, started on first use, with the environment it then has."""

    def __init__(self):
        self.proc: subprocess.Popen | None = None
        self.env: dict[str, str] = {}
        self.lock = threading.Lock()  # one run at a time: the server waits for each child
        self.pending = b""  # replies read from the pipe but not yet returned

    def serves(self, env: dict[str, str]) -> bool:
        """Whether a run with environment ``env`` is forked: the server's own, or the one it will start with."""
        if env.get(DISABLE_ENV, "1") == "0":
            return False
        return self.proc is None or _without(PER_TEST, env) == _without(PER_TEST, self.env)

    def run(self, argv: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
        with self.lock, tempfile.TemporaryDirectory(prefix="boxpush-run-") as folder:
            if self.proc is None or self.proc.poll() is not None:
                self.env = env
                self.proc = subprocess.Popen(
                    [sys.executable, __file__], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
                )
                self.pending = b""
            out, err = (Path(folder) / name for name in ("stdout", "stderr"))
            out.touch(), err.touch()
            request = {"argv": argv, "cwd": str(cwd), "env": env, "stdout": str(out), "stderr": str(err)}
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
            pid = self._reply(None)["pid"]
            try:
                returncode = self._reply(timeout)["returncode"]
            except subprocess.TimeoutExpired:
                os.kill(pid, signal.SIGKILL)  # as subprocess.run does: kill the child, then raise
                self._reply(None)
                raise subprocess.TimeoutExpired(argv, timeout, out.read_text(), err.read_text()) from None
            cmd = [sys.executable, *argv]
            return subprocess.CompletedProcess(cmd, returncode, out.read_text(), err.read_text())

    def _reply(self, timeout: float | None) -> dict:
        """The next reply line, read from the pipe's descriptor itself: a buffered reader could hold both of a
        run's replies while ``select`` waits for the second."""
        fd = self.proc.stdout.fileno()
        while b"\n" not in self.pending:
            if not select.select([fd], [], [], timeout)[0]:
                raise subprocess.TimeoutExpired(self.proc.args, timeout)
            chunk = os.read(fd, 4096)
            if not chunk:
                raise RuntimeError(f"the script server (tests/script_server.py) exited with {self.proc.wait()}")
            self.pending += chunk
        line, self.pending = self.pending.split(b"\n", 1)
        return json.loads(line)

    def close(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)


def _without(keys: set[str], env: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in env.items() if k not in keys}


if __name__ == "__main__":
    serve()
