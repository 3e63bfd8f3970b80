"""Fig. 5's diagonal in a variant world (e.g. the 75-input network), tested like the study's, against the study's.

    python -m boxpush.studies.variant_diagonal BASELINE_DIR VARIANT_DIR [--out JSON]

``BASELINE_DIR`` is the Fig. 5 study's fig5-report folder (``transfer/transfer.json``: its matrix, whose
diagonal cells at noise 0 are claim 1's). ``VARIANT_DIR`` holds ``diagonal/n<i>/transfer.json``: one file per
training size i, each ``evaluate.py``'s cell N_i^i (test size i) of the variant's kept networks at noise 0
(``scripts/reproduce_study.sh fig5v-report``). Both must be measured alike: the same episodes per cell,
evaluation seed, C_r, score, test task and world (but the observation layout, which is what a variant may
change), and per size the same kept and available replicas (else refused).

Reported (the test stated in docs/reproduction.md, "The 75-input question"):

* claim 1 on the variant's diagonal, as Fig. 5's claim 1 (``fig5_claims.diagonal_above_90``: every N_i^i's
  interval at the study's family level, 1 − 0.05/7, above 90), marked "incomplete" while sizes are missing;
* each size's N_i^i, variant minus baseline, and the diagonal mean (each size weighing the same, over the
  sizes both have) variant minus baseline: the two studies share no replica, so each difference's variance is
  the sum of both studies' row terms (``fig5_claims.difference_ci``), with its 95 % and family intervals.
  These are reported, not tested (no outcome was stated for them). Both are evaluated with the same seed, so
  from the same start poses, which correlates them positively: the intervals are, if anything, too wide.

Writes every number to ``--out`` (default VARIANT_DIR/diagonal.json) and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .fig5_claims import (
    FAMILY_CONFIDENCE,
    UNTESTED,
    Matrix,
    diagonal_above_90,
    diagonal_matrix,
    difference_ci,
    fmt,
    group,
    with_family,
)

SAME = ("episodes", "seed", "rotation_weight", "score", "test_task")  # and the world, and per size top_k and
# replicas_available
SIZES = list(range(1, 11))  # claim 1 is about every size 1-10


def protocols(folder: Path) -> dict[int, dict]:
    """Each diagonal file's protocol, by training size."""
    out = {}
    for path in sorted(folder.glob("n*/transfer.json"), key=lambda p: int(p.parent.name[1:])):
        p = json.loads(path.read_text())["protocol"]
        out[p["train_sizes"][0]] = {**p, "path": str(path)}
    return out


def check_alike(base: dict, variant: dict[int, dict], noise: list[float]) -> None:
    """Refuse a variant diagonal measured otherwise than the baseline's matrix."""
    if 0.0 not in noise:
        raise ValueError(f"the variant's diagonal has no noise-0 level (noise {noise}); claim 1 is stated at noise 0")
    for i, p in variant.items():
        if i not in base["train_sizes"]:
            raise ValueError(f"{p['path']}: the baseline has no row of training size {i}")
        pairs = [(k, p.get(k), base.get(k)) for k in SAME]
        world = lambda q: {k: v for k, v in (q.get("world") or {}).items() if k != "obs_scalars"}  # noqa: E731
        pairs.append(("world (but obs_scalars)", world(p), world(base)))
        pairs += [
            (f"{k} of size {i}", p.get(k, {}).get(str(i)), base.get(k, {}).get(str(i)))
            for k in ("top_k", "replicas_available")
        ]
        for key, theirs, ours in pairs:
            if theirs != ours:
                raise ValueError(
                    f"{p['path']}: {key} = {theirs}, the baseline's {ours}: the diagonals would not be measured alike"
                )


def compare(baseline: Path, variant: Path) -> dict:
    base = Matrix.load(baseline / "transfer" / "transfer.json")
    base_protocol = json.loads((baseline / "transfer" / "transfer.json").read_text())["protocol"]
    var = diagonal_matrix(variant / "diagonal")
    if var is None:
        raise ValueError(f"{variant / 'diagonal'} holds no n<i>/transfer.json")
    check_alike(base_protocol, protocols(variant / "diagonal"), var.noise)
    claim, test, numbers, verdict = diagonal_above_90(var)
    if not set(SIZES) <= set(var.train_sizes) and verdict != UNTESTED:
        verdict = f"incomplete ({verdict} on trained sizes {', '.join(map(str, var.train_sizes))})"
    kb, kv = base.noise.index(0.0), var.noise.index(0.0)
    sizes = [i for i in var.train_sizes if i in base.train_sizes and i in base.test_sizes]
    per_size = {
        i: with_family(difference_ci((var, group(var, [(i, i)], kv)), (base, group(base, [(i, i)], kb)))) for i in sizes
    }
    mean = with_family(
        difference_ci((var, group(var, [(i, i) for i in sizes], kv)), (base, group(base, [(i, i) for i in sizes], kb)))
    )
    return {
        "baseline": str(baseline),
        "variant": str(variant),
        "sizes": sizes,
        "family_confidence": FAMILY_CONFIDENCE,
        "claim_1": {"claim": claim, "test": test, "numbers": numbers, "verdict": verdict},
        "variant_minus_baseline": {"per_size": per_size, "diagonal_mean": mean},
    }


def markdown(result: dict) -> str:
    c = result["claim_1"]
    diff = result["variant_minus_baseline"]
    lines = [
        f"Claim 1 ({c['claim']}; {c['test']}) on the variant's diagonal: **{c['verdict']}**; family lower bound "
        f"above 90 at sizes {c['numbers']['lower_bound_above_90'] or 'none'}.",
        "",
        "| i | N_i^i, variant (95 % interval; family) | variant minus baseline (95 %; family) |",
        "|---:|---|---|",
    ]
    for i in result["sizes"]:
        lines.append(f"| {i} | {fmt(c['numbers']['diagonal'][i])} | {fmt(diff['per_size'][i])} |")
    lines.append(f"| mean | | {fmt(diff['diagonal_mean'])} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m boxpush.studies.variant_diagonal",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("baseline", type=Path, help="the Fig. 5 study's fig5-report folder (transfer/transfer.json)")
    ap.add_argument("variant", type=Path, help="the variant's folder (diagonal/n<i>/transfer.json)")
    ap.add_argument("--out", type=Path, default=None, help="JSON of every number (default: VARIANT/diagonal.json)")
    args = ap.parse_args(argv)
    try:
        result = compare(args.baseline, args.variant)
    except (OSError, ValueError, KeyError, TypeError) as exc:  # a missing, malformed or unlike file
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    out = args.out or args.variant / "diagonal.json"
    try:
        out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    except OSError as exc:
        print(f"boxpush: error: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
