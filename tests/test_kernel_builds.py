"""The native kernel built for another CPU computes what this CPU's build computes.

ARM64 (NEON) has no machine here: where an aarch64 cross compiler and QEMU's user-mode emulator are
installed (Debian: gcc-aarch64-linux-gnu, qemu-user), the kernel is built for ARM64 and for this CPU, both
run three updates and a forward on the same inputs (tests/kernel_harness.c), and every output must agree to
float32 rounding at their scale (both targets fuse multiply-adds; how many outputs agree to the bit depends
on how the compiler schedules this CPU's build). Elsewhere these tests skip and say why."""

import shutil
import struct
import subprocess

import numpy as np
import pytest

from boxpush.learners import native

HARNESS = native.SOURCE.parents[2] / "tests" / "kernel_harness.c"


def floats(text: str) -> list[float]:
    return [struct.unpack(">f", bytes.fromhex(line))[0] for line in text.split()]


def run_build(cc: list[str], flags: tuple, out, runner: list[str] = ()) -> list[float]:
    subprocess.run(
        [*cc, *native.COMMON_FLAGS[:2], *flags, "-I", str(native.SOURCE.parent), "-o", str(out), str(HARNESS), "-lm"],
        check=True,
        capture_output=True,
        text=True,
    )
    done = subprocess.run([*runner, str(out)], check=True, capture_output=True, text=True, timeout=300)
    return floats(done.stdout)


@pytest.mark.skipif(
    not (shutil.which("aarch64-linux-gnu-gcc") and shutil.which("qemu-aarch64")),
    reason="no aarch64 cross compiler and qemu-aarch64 (apt: gcc-aarch64-linux-gnu qemu-user)",
)
def test_the_arm64_build_computes_what_this_cpus_build_computes(tmp_path):
    if native.unavailable_reason():
        pytest.skip(f"native kernel: {native.unavailable_reason()}")
    here = run_build([native._compiler()], native.ISAS[native.default_isa()][0], tmp_path / "here")
    # -mcpu=native means the build machine's CPU; for a cross build, a common ARM64 server core
    arm = run_build(
        ["aarch64-linux-gnu-gcc"],
        ("-mcpu=neoverse-n1", "-Wno-psabi", "-static"),
        tmp_path / "arm",
        runner=["qemu-aarch64"],
    )
    assert len(arm) == len(here) > 100_000
    here, arm = np.array(here), np.array(arm)
    # Float32 rounding at the outputs' scale (weights, moments and Q-values of about 0.01-1): on a Zen 1 nearly
    # every output agreed to the bit, on a Zen 3 (gcc -march=native, AVX2) a quarter differ in their last
    # bits, by at most 9e-8; a different computation would differ in most outputs, and by far more.
    off = np.abs(here - arm) > 4e-6 * np.maximum(np.abs(here), 0.1)
    assert not off.any(), list(zip(here[off][:5], arm[off][:5]))
    assert np.abs(here - arm).mean() <= 1e-6 * np.abs(here).mean()  # 2e-9 relative on the Zen 3
