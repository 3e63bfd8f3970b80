"""The suite's script runner (tests/script_server.py): a forked run behaves as ``python <script>`` would."""

import os
import subprocess
import textwrap

import helpers
import pytest
from script_server import DISABLE_ENV

forking = pytest.mark.skipif(os.environ.get(DISABLE_ENV) == "0", reason=f"{DISABLE_ENV}=0: every run is fresh")

SCRIPT = textwrap.dedent(
    """
    import atexit, os, sys, threading, time
    print("preloaded" if "torch" in sys.modules else "fresh")
    print(sys.argv, os.getcwd(), sys.path[0], os.environ.get("BOXPUSH_PROBE"))
    print("to stderr", file=sys.stderr)
    atexit.register(lambda: print("atexit ran"))
    threading.Thread(target=lambda: (time.sleep(0.2), print("thread joined"))).start()
    if sys.argv[1] == "raise":
        raise ValueError("raised")
    if sys.argv[1] == "hang":
        sys.stdout.flush()
        time.sleep(60)
    sys.exit(int(sys.argv[1]))
    """
)


@pytest.fixture
def script(tmp_path):
    path = tmp_path / "probe" / "probe.py"
    path.parent.mkdir()
    path.write_text(SCRIPT)
    return path


@forking
def test_a_forked_run_has_its_own_argv_folder_streams_exit_status_and_shutdown(script, tmp_path):
    proc = helpers.run_script(script, "3", cwd=tmp_path)
    lines = proc.stdout.splitlines()
    assert lines[0] == "preloaded"  # forked from the server
    assert lines[1] == f"[{str(script)!r}, '3'] {tmp_path} {script.parent} None"
    assert proc.stderr == "to stderr\n" and proc.returncode == 3
    assert lines[2:] == ["thread joined", "atexit ran"]  # the interpreter shut down as after a script


def test_an_uncaught_exception_exits_1_with_its_traceback(script, tmp_path):
    proc = helpers.run_script(script, "raise", cwd=tmp_path)
    assert proc.returncode == 1
    assert "Traceback" in proc.stderr and proc.stderr.rstrip().endswith("ValueError: raised")


@forking
def test_a_run_past_its_timeout_is_killed(script, tmp_path):
    with pytest.raises(subprocess.TimeoutExpired) as info:
        helpers.run_script(script, "hang", cwd=tmp_path, timeout=3)
    assert "preloaded" in info.value.output
    assert helpers.run_script(script, "0", cwd=tmp_path).returncode == 0  # the server serves the next run


def test_another_environment_gets_a_fresh_interpreter(script, tmp_path):
    """A variable read at import time (BOXPUSH_FAULT, ATEN_CPU_CAPABILITY) must reach a fresh import."""
    proc = helpers.run_script(script, "0", cwd=tmp_path, env={"BOXPUSH_PROBE": "yes"})
    assert proc.stdout.splitlines()[0] == "fresh" and proc.stdout.splitlines()[1].endswith(" yes")
    fresh = helpers.run_script(script, "0", cwd=tmp_path, env={"BOXPUSH_TESTS_FORK": "0"})
    assert fresh.stdout.splitlines()[0] == "fresh"


def test_a_module_runs_as_python_dash_m(tmp_path):
    (tmp_path / "probe_module.py").write_text("import sys\nprint(sys.argv, sys.path[0])\n")
    proc = helpers.run_script("-m", "probe_module", "x", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"[{str(tmp_path / 'probe_module.py')!r}, 'x'] {tmp_path}\n"
