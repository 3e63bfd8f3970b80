"""How much one open choice of the world moves the headline numbers of one team size, with replica-level intervals.

    python -m boxpush.studies.sensitivity BASELINE_DIR NAME=VARIANT_DIR [NAME=VARIANT_DIR ...] [--size 8]
           [--out JSON]

Each folder holds ``transfer/transfer.json`` (``evaluate.py``'s matrix, holding the row of training size
``--size`` at noise 0 and 0.1) and, optionally, ``training.csv`` (``analysis.training_table``). The baseline
is the Fig. 5 study (``docs/reproduction/paper_fig5``); a variant is the same size trained with one env key
changed (``scripts/reproduce_study.sh sensitivity``). Per variant, beside the baseline:

* N_i^i, the upward mean (cells j > i), the downward mean (j < i), and the row's mean change from no random
  actions to 10 % (each cell weighing the same), with ``fig5_claims.linear_ci``'s interval over kept
  replicas, and the variant minus the baseline: two rows that share no replica, so the difference's variance
  is the sum of the two rows' terms, with Welch–Satterthwaite's df;
* the final greedy score of all replicas (``training.csv``): the mean with its bootstrap interval, and the
  difference with ``inference.difference`` (bootstrap interval, Welch's p, Hedges' g, the smallest
  difference the design detects with 80 % power) where both folders record every replica's score;
* the test stated in docs/reproduction.md ("Sensitivity to two open choices", as amended): the variant **moves nothing** if
  each of these five differences lies within ±``MARGIN`` points. Each difference is read from its interval
  at 1 − 0.05/5 (``FAMILY_CONFIDENCE``: Bonferroni over the five): holds if every interval lies inside the
  margin (two one-sided tests on each), does not hold if one lies wholly outside it (a move larger than the
  margin), not established otherwise (also when a difference has no interval).

A variant is tested in its own world (the world it was trained in), under the baseline's protocol (test sizes,
noise levels, episodes, seed, C_r, score, and the row's kept and available replicas); another is refused. Writes every number to ``--out`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..analysis.inference import bootstrap_ci, difference
from ..evaluation.merge import recorded_world
from ..stats import CONFIDENCE
from .fig5_claims import FAILS, HOLDS, OPEN, Matrix, fmt, interval_at, linear_ci

SAME = ("test_sizes", "noise", "episodes", "seed", "rotation_weight", "score")  # and the row's kept replicas
STATISTICS = ("N_i^i", "upward mean (j > i)", "downward mean (j < i)", "row change, 10 % random actions")
FINAL = "final greedy score, all replicas"
TESTED = (*STATISTICS, FINAL)  # the five differences of the "moves nothing" test
MARGIN = 5.0  # points: a smaller move counts as none (the margin of Fig. 5's comparisons, docs/reproduction.md)
FAMILY_CONFIDENCE = 1 - (1 - CONFIDENCE) / len(TESTED)


def row_of(path: Path, size: int) -> tuple[Matrix, dict]:
    """The matrix of one folder cut to the row of training size ``size``, and its protocol."""
    m = Matrix.load(path)
    protocol = json.loads(Path(path).read_text())["protocol"]
    if size not in m.train_sizes:
        raise ValueError(f"{path} has no row of training size {size} (it has {m.train_sizes})")
    r = m.train_sizes.index(size)
    return Matrix(
        m.noise, [size], m.test_sizes, m.mean[:, r : r + 1], m.replica_mean[:, r : r + 1], m.replica_episodes[r : r + 1]
    ), protocol


def stack(a: Matrix, b: Matrix) -> Matrix:
    """Two one-row matrices as the rows [a, b] of one (their replica axes padded to the longer)."""
    K = max(a.replica_mean.shape[-1], b.replica_mean.shape[-1])
    pad = lambda x, v: np.concatenate([x, np.full((*x.shape[:-1], K - x.shape[-1]), v, x.dtype)], -1)
    return Matrix(
        a.noise,
        [a.train_sizes[0], b.train_sizes[0]],
        a.test_sizes,
        np.concatenate([a.mean, b.mean], 1),
        np.concatenate([pad(a.replica_mean, np.nan), pad(b.replica_mean, np.nan)], 1),
        np.concatenate([pad(a.replica_episodes, 0), pad(b.replica_episodes, 0)], 0),
    )


def weights(m: Matrix, size: int, row: int) -> dict[str, np.ndarray | None]:
    """Weights [P, 2, J] of each statistic on row ``row`` of a stacked matrix (None: its cells are missing)."""
    J, k0 = m.test_sizes, m.noise.index(0.0)
    k1 = m.noise.index(0.1) if 0.1 in m.noise else None

    def mean_of(js, k):
        if not js or k is None:
            return None
        w = m.zeros()
        for j in js:
            w[k, row, J.index(j)] += 1 / len(js)
        return w

    change = None if k1 is None else mean_of(J, k1) - mean_of(J, k0)
    return {
        "N_i^i": mean_of([size] if size in J else [], k0),
        "upward mean (j > i)": mean_of([j for j in J if j > size], k0),
        "downward mean (j < i)": mean_of([j for j in J if j < size], k0),
        "row change, 10 % random actions": change,
    }


def final_scores(folder: Path, size: int) -> np.ndarray | None:
    """Every replica's final greedy score of the one run of team size ``size`` in the folder's training.csv."""
    path = folder / "training.csv"
    if not path.exists():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if int(r["n_agents"]) == size]
    if len(rows) > 1:
        raise ValueError(f"{path} has {len(rows)} runs of team size {size}; the comparison needs one")
    return np.array(json.loads(rows[0]["final_scores"]), float) if rows else None


def compare(baseline: Path, variants: dict[str, Path], size: int) -> dict:
    base, base_protocol = row_of(baseline / "transfer" / "transfer.json", size)
    base_scores = final_scores(baseline, size)
    out = {"size": size, "baseline": str(baseline), "variants": {}}
    for name, folder in variants.items():
        var, protocol = row_of(folder / "transfer" / "transfer.json", size)
        row = lambda q, key: q[key][str(size)]
        for key, ours, theirs in [
            *((k, protocol[k], base_protocol[k]) for k in SAME),
            *(
                (f"{k} of size {size}", row(protocol, k), row(base_protocol, k))
                for k in ("top_k", "replicas_available")
            ),
        ]:
            if ours != theirs:
                raise ValueError(
                    f"{folder}: {key} = {ours}, the baseline's {theirs}: the rows would not be measured alike"
                )
        m = stack(base, var)
        wb, wv = weights(m, size, 0), weights(m, size, 1)
        numbers = {}
        for s in STATISTICS:
            if wb[s] is None:
                continue
            d = linear_ci(m, wv[s] - wb[s])
            numbers[s] = {
                "baseline": linear_ci(m, wb[s]),
                "variant": linear_ci(m, wv[s]),
                "variant_minus_baseline": {**d, "ci_family": interval_at(d, FAMILY_CONFIDENCE)},
            }
        scores = final_scores(folder, size)
        if scores is not None:
            entry = {"variant": {"value": float(scores.mean()), "ci95": bootstrap_ci(scores), "replicas": len(scores)}}
            if base_scores is not None:
                entry["baseline"] = {
                    "value": float(base_scores.mean()),
                    "ci95": bootstrap_ci(base_scores),
                    "replicas": len(base_scores),
                }
                entry["variant_minus_baseline"] = {
                    **difference(scores, base_scores),
                    "ci_family": difference(scores, base_scores, confidence=FAMILY_CONFIDENCE)["ci95"],
                }
            numbers[FINAL] = entry
        # in today's record layout (older matrices record the T among the env keys, and include_beta), or None
        # where a matrix predates the world's record
        a, b = (None if q.get("world") is None else recorded_world(q["world"]) for q in (base_protocol, protocol))
        changed = (
            None
            if a is None or b is None
            else {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}
        )
        out["variants"][name] = {
            "folder": str(folder),
            "world_changes": changed,
            "numbers": numbers,
            "moves_nothing": moves_nothing(numbers),
        }
    return out


def moves_nothing(numbers: dict) -> dict:
    """The stated test (module docstring) on one variant's differences."""
    intervals = {
        s: numbers[s]["variant_minus_baseline"]["ci_family"]
        for s in TESTED
        if s in numbers and "variant_minus_baseline" in numbers[s]
    }
    intervals = {s: iv for s, iv in intervals.items() if all(map(math.isfinite, iv))}
    beyond = [s for s, (lo, hi) in intervals.items() if hi < -MARGIN or lo > MARGIN]
    inside = len(intervals) == len(TESTED) and all(-MARGIN < lo and hi < MARGIN for lo, hi in intervals.values())
    return {
        "outcome": FAILS if beyond else HOLDS if inside else OPEN,
        "margin": MARGIN,
        "family_confidence": FAMILY_CONFIDENCE,
        "moved_beyond_margin": beyond,
        "not_tested": [s for s in TESTED if s not in intervals],
    }


def markdown(result: dict) -> str:
    names = list(result["variants"])
    head = (
        f"| statistic (i = {result['size']:d}) | baseline | "
        + " | ".join(f"{n} | {n} − baseline" for n in names)
        + " |"
    )
    lines = [head, "|---|---|" + "---|---|" * len(names)]
    stats_ = list(dict.fromkeys(s for v in result["variants"].values() for s in v["numbers"]))
    for s in stats_:
        cells = []
        base = next((v["numbers"][s].get("baseline") for v in result["variants"].values() if s in v["numbers"]), None)
        for n in names:
            e = result["variants"][n]["numbers"].get(s, {})
            d = e.get("variant_minus_baseline")
            if d is not None and "difference" in d:  # inference.difference of two groups of replicas
                d = {"value": d["difference"], "ci95": d["ci95"], "ci_family": d["ci_family"]}
            cells += [fmt(e.get("variant")), "n/a (baseline's replicas not recorded)" if d is None and e else fmt(d)]
        lines.append(f"| {s} | {fmt(base)} | " + " | ".join(cells) + " |")
    lines.append("")
    for n in names:
        t = result["variants"][n]["moves_nothing"]
        detail = [f"beyond ±{t['margin']:g}: {', '.join(t['moved_beyond_margin'])}"] if t["moved_beyond_margin"] else []
        detail += [f"no interval: {', '.join(t['not_tested'])}"] if t["not_tested"] else []
        lines.append(
            f"- {n} moves nothing (every difference within ±{t['margin']:g} points on its "
            f"{100 * t['family_confidence']:.0f} % interval): **{t['outcome']}**"
            + (f" ({'; '.join(detail)})" if detail else "")
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m boxpush.studies.sensitivity",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("baseline", type=Path, help="folder with transfer/transfer.json (and training.csv) of the baseline")
    ap.add_argument("variants", nargs="+", help="NAME=FOLDER, each with transfer/transfer.json (and training.csv)")
    ap.add_argument("--size", type=int, default=8, help="the training team size compared (default 8)")
    ap.add_argument("--out", type=Path, default=None, help="JSON of every number (default: print only)")
    args = ap.parse_args(argv)
    try:
        variants = {}
        for spec in args.variants:
            name, sep, folder = spec.partition("=")
            if not sep or not name or not folder:
                raise ValueError(f"a variant is NAME=FOLDER, got {spec!r}")
            variants[name] = Path(folder)
        result = compare(args.baseline, variants, args.size)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(markdown(result))
    for name, v in result["variants"].items():
        changes = v["world_changes"]
        print(
            f"{name}: "
            + (
                "world changes not recorded (the baseline's matrix predates it)"
                if changes is None
                else f"world changes (baseline, variant): {changes}"
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
