"""The benchmark scripts run and print their tables (their numbers are measurements, not asserted)."""

import re

import helpers
import pytest

ROOT = helpers.ROOT


def run(script: str, *args: str) -> str:
    done = helpers.run_script(script, *args, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_train_throughput_prints_every_column_for_each_config():
    out = run("benchmarks/train_throughput.py", "--configs", "2x2", "--seconds", "0.3", "--repeats", "2")
    (row,) = [line for line in out.splitlines() if line.startswith("| 2 | 2 |")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 14
    rates = [float(re.sub(r"[,x%]|\s*\(.*\)", "", c)) for c in cells[2:]]
    assert all(r > 0 for r in rates), row


def test_env_throughput_prints_a_row_per_team_size_with_the_rewards_ratio():
    out = run(
        "benchmarks/env_throughput.py",
        *(
            "--batches",
            "2",
            "--agents",
            "2",
            "3",
            "--seconds",
            "0.1",
            "--tasks",
            "t",
            "--rewards",
            "full",
            "difference",
        ),
    )
    rows = [line for line in out.splitlines() if re.match(r"\| [23] \| 2 \|", line)]
    assert len(rows) == 2, out[-1500:]
    for row in rows:  # n, B, full, difference, difference / full, raw, env / raw, naive
        cells = [float(re.sub(r"[,%]", "", c)) for c in row.strip("|").split("|")]
        assert len(cells) == 8 and all(c > 0 for c in cells), row


def test_update_profile_accounts_for_the_update():
    # every operator listed: which come first depends on the machine's load (a 4-row cut once listed neither)
    out = run("benchmarks/update_profile.py", "--config", "2x3", "--updates", "3", "--rows", "1000")
    assert "| _fused_adam_ |" in out and "| bmm |" in out and " others |" not in out, out[-1500:]
    limit = re.search(r"physical limit .*: ([\d.]+) ms .* measured ([\d.]+) ms", out)
    assert limit and 0 < float(limit.group(1)) and float(limit.group(2)) > 0, out[-800:]
    for part in ("the batched matrix products", "the fused Adam step", "everything else"):
        assert part in out


def test_update_profile_of_the_native_update_times_each_part():
    out = run("benchmarks/update_profile.py", "--config", "2x3", "--updates", "3", "--native")
    parts = re.findall(r"^\| ([^|]+) \| ([\d.]+) \|", out, re.M)
    assert len(parts) == 10 and all(float(ms) >= 0 for _, ms in parts), out[-800:]
    assert sum(float(ms) for _, ms in parts) > 0
    limit = re.search(r"products at the matmul peak: ([\d.]+) ms .* measured ([\d.]+) ms", out)
    assert limit and float(limit.group(1)) > 0 and float(limit.group(2)) > 0, out[-800:]


def test_kernel_ab_times_two_kernel_sources_beside_the_fused_update():
    from boxpush.learners import native

    if native.unavailable_reason():
        pytest.skip(f"native kernel: {native.unavailable_reason()}")
    source = str(native.SOURCE)
    out = run("benchmarks/kernel_ab.py", source, source, "--configs", "2x2", "--rounds", "1", "--seconds", "0.05")
    assert out.startswith("machine: ")
    (row,) = [line for line in out.splitlines() if line.startswith("| 2 | 2 |")]
    times = [float(c) for c in row.strip("|").split("|")[2:]]
    assert len(times) == 3 and all(t > 0 for t in times), row


def test_ab_lockstep_compares_a_checkout_with_itself_pair_by_pair():
    out = run(
        "benchmarks/ab_lockstep.py", ".", ".", "--config", "2x1", "--pairs", "3", "--burst", "0.1", "--warmup", "1"
    )
    rates = re.findall(r"^(old|new): steps/s median ([\d.]+), range ([\d.]+)-([\d.]+) over 3 bursts$", out, re.M)
    assert [r[0] for r in rates] == ["old", "new"] and all(float(x) > 0 for r in rates for x in r[1:]), out[-800:]
    ratio = re.search(r"^new / old: ([\d.]+) \(95 % interval ([\d.]+)-([\d.]+), 3 pairs", out, re.M)
    assert ratio and float(ratio.group(2)) <= float(ratio.group(1)) <= float(ratio.group(3)), out[-800:]
    assert re.search(r"^(new is|not established)", out, re.M), out[-800:]


def test_train_throughput_device_table_runs_with_the_cpu_as_the_device():
    out = run(
        "benchmarks/train_throughput.py", "--device", "cpu", "--configs", "2x2", "--seconds", "0.2", "--repeats", "1"
    )
    (row,) = [line for line in out.splitlines() if line.startswith("| 2 | 2 |")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 9 and "cpu fused loop" in out, out[-800:]
    assert all(float(re.sub(r"[,x]|\s*\(.*\)", "", c)) > 0 for c in cells[2:]), row
