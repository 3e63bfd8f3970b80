"""The suite's way to run ``python <script> <args>``: forked from a server that has imported torch, tensordict,
torchrl, Hydra and boxpush once, instead of a fresh interpreter that spends 3 s of CPU importing them each
time (docs/benchmarks.md, "The test suite").

Each run is still its own process, started as the script's ``__main__`` with its own ``sys.argv``, working
folder, standard streams, exit status and freshly seeded torch and numpy generators, so signals, exit codes
and a crash stay the child's. What a fresh interpreter would do differently:
- read environment variables at import time (``BOXPUSH_FAULT``, ``ATEN_CPU_CAPABILITY``): a run whose
  environment differs from the server's (a test's ``env=``, or a changed ``os.environ``; pytest's per-test
  marker aside) therefore gets a fresh interpreter, as does every run with ``BOXPUSH_TESTS_FORK=0`` and every
  run where CUDA is available (forking after torch has looked at CUDA is not safe);
- import the modules in the script's own order: an import cycle or a missing import shows only in a fresh
  interpreter, which train.py, design.py, evaluate.py and the Slurm jobs still get in the tests that start
  them with ``subprocess.Popen`` (kills, signals) and in ``test_reliability``'s refused evaluation;
- share the server's hash seed: a comparison of two runs bit for bit runs one side fresh
  (``test_train``'s same-seed test);
- not wait for processes that the script leaves behind holding its output (``subprocess.run`` waits for
  them).
The server runs no torch operation; its one other thread is OpenBLAS's, which is built to survive a fork.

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
START_S = 300  # a guard against a server that hangs while importing, not a measure of speed
PER_TEST = {"PYTEST_CURRENT_TEST"}  # set by pytest for each test; read by nothing at import time
# what the scripts import before their work starts (train.py, evaluate.py, design.py); the rest is quick
PRELOAD = ("torch", "tensordict", "torchrl", "hydra", "omegaconf", "pymunk", "boxpush.training.entry",
           "boxpush.training.trainer")  # fmt: skip


def serve() -> None:
    """Reply ``{"ready": true}`` once imported; then fork one child per request, and reply ``{"pid": …}`` once
    it runs and ``{"pid": …, "returncode": …}`` when it ends.
    A child leaves this function only through its script's exit (``SystemExit`` or an exception), so the
    interpreter shuts down as after ``python <script>``: threads joined, ``atexit`` run, streams flushed."""
    import importlib
    import multiprocessing.process
    import runpy

    import numpy
    import torch

    for name in PRELOAD:
        importlib.import_module(name)
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # a stray print of the server's goes to its stderr, not into the replies
    print(json.dumps({"ready": True}), file=replies)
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
            multiprocessing.process.ORIGINAL_DIR = os.getcwd()  # what loky's workers start in
            torch.seed(), numpy.random.seed()  # as a fresh interpreter's: not the server's, shared by every child
            argv = request["argv"]
            if argv[0] == "-m":  # python -m <module>: sys.path[0] is the working folder, sys.argv[0] the file
                sys.argv, sys.path[0] = argv[1:], os.getcwd()
                runpy.run_module(argv[1], run_name="__main__", alter_sys=True)
            else:  # python <script>: sys.path[0] is the script's folder, __file__ absolute
                sys.argv, sys.path[0] = list(argv), os.path.dirname(os.path.realpath(argv[0]))
                runpy.run_path(os.path.abspath(argv[0]), run_name="__main__")
            raise SystemExit(0)
        print(json.dumps({"pid": pid}), file=replies)
        _, status = os.waitpid(pid, 0)
        print(json.dumps({"pid": pid, "returncode": os.waitstatus_to_exitcode(status)}), file=replies)


class ScriptServer:
    """The client: one server per test process, started on first use with ``env``, the only environment it
    serves."""

    def __init__(self, env: dict[str, str]):
        self.env = dict(env)
        self.proc: subprocess.Popen | None = None
        self.lock = threading.Lock()  # one run at a time: the server waits for each child
        self.pending = b""  # replies read from the pipe but not yet returned

    def serves(self, env: dict[str, str]) -> bool:
        """Whether a run with environment ``env`` is forked (the module's docstring says when it is not)."""
        import torch

        if env.get(DISABLE_ENV, "1") == "0" or torch.cuda.is_available():
            return False
        return _without(PER_TEST, env) == _without(PER_TEST, self.env)

    def run(self, argv: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
        """``subprocess.run([sys.executable, *argv], cwd=cwd, env=env, capture_output=True, text=True,
        timeout=timeout)``, forked; after anything unexpected (a timeout's race, an interrupt) the server is
        stopped, so that no later run reads this run's replies."""
        with self.lock, tempfile.TemporaryDirectory(prefix="boxpush-run-") as folder:
            starting = False
            if self.proc is None or self.proc.poll() is not None:
                self.proc = subprocess.Popen(
                    [sys.executable, __file__], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=self.env
                )
                self.pending = b""
                starting = True
            out, err = (Path(folder) / name for name in ("stdout", "stderr"))
            out.touch(), err.touch()
            request = {"argv": argv, "cwd": str(cwd), "env": env, "stdout": str(out), "stderr": str(err)}
            pid = None
            try:
                if starting:
                    self._reply(START_S)  # its imports: not part of the first run's timeout
                self.proc.stdin.write((json.dumps(request) + "\n").encode())
                self.proc.stdin.flush()
                pid = self._reply(timeout)["pid"]
                ended = self._reply(timeout)
                assert ended["pid"] == pid, (ended, pid)
            except subprocess.TimeoutExpired:
                self._stop(pid)  # as subprocess.run does: kill the child, then raise
                raise subprocess.TimeoutExpired(argv, timeout, out.read_text(), err.read_text()) from None
            except BaseException:
                self._stop(pid)
                raise
            return subprocess.CompletedProcess(
                [sys.executable, *argv], ended["returncode"], out.read_text(), err.read_text()
            )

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

    def _stop(self, child: int | None) -> None:
        """Kill the run's child and the server; the next run starts a new server."""
        for pid in (child, self.proc.pid):
            try:
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:  # it had ended (and the server reaped it)
                pass
        self.proc.wait()
        self.proc = None

    def close(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)


def _without(keys: set[str], env: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in env.items() if k not in keys}


if __name__ == "__main__":
    serve()
