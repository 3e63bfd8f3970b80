"""Publish the networks a transfer matrix keeps, so that anyone can recompute the matrix without training.

    python -m boxpush.evaluation.kept outputs/sweeps/paper_fig5 --out docs/reproduction/paper_fig5/networks
    python evaluate.py sources=[docs/reproduction/paper_fig5/networks]

For each training team size i of the sources, the replicas ``evaluate.py``'s top_k rule keeps (by default the
best half by final greedy score), in rank order, in one file ``kept_networks_n<i>.pt``: their parameters
(float16 by default: about 28 kB per network with the paper's layers, so 5 replicas of every size 1–10 take
7.8 MB), final scores, the number of replicas they were the best of, the run each came from, and the world,
task, reward and observation layout they were trained with. ``evaluate.py`` reads such a file as a source;
with the same top_k rule it keeps the same replicas in the same order, so a float32 export gives exactly the
matrix of the runs (tested) and a float16 export the matrix of the rounded networks. A matrix meant to be
recomputed from published files is therefore evaluated from those files.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from ..errors import BoxpushError
from ..training.checkpoint import FINAL, atomic_save
from .sources import KEPT_FORMAT, EvaluationError, kept_file_name, load_pools, top_k

DTYPES = {"float16": torch.float16, "float32": torch.float32}


def export_kept(
    sources: list,
    out: Path,
    k: int | None = None,
    rotation_weight: float | None = None,
    dtype: str = "float16",
    log=print,
) -> list[Path]:
    """Write the kept replicas of every training size in ``sources`` to ``out``/kept_networks_n<i>.pt."""
    if dtype not in DTYPES:
        raise EvaluationError(f"dtype must be one of {', '.join(DTYPES)}, got {dtype!r}")
    pools, _ = load_pools(sources, rotation_weight)
    chosen, converted = {}, {}
    for i, pool in pools.items():  # every size converted and checked before a file is written
        chosen[i] = top_k(pool, k)
        converted[i] = {name: p[chosen[i]].to(DTYPES[dtype]) for name, p in pool.params.items()}
        overflow = [name for name, p in converted[i].items() if not torch.isfinite(p).all()]
        if overflow:  # float16 stops at 65,504
            raise EvaluationError(f"training size {i}: {', '.join(overflow)} do not fit {dtype}; use --dtype float32")
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise EvaluationError(f"cannot write to {out}: {exc.strerror or exc}") from None
    written = []
    for i, pool in pools.items():
        kept, params = chosen[i], converted[i]
        path = out / kept_file_name(i)
        atomic_save(
            {
                "format": KEPT_FORMAT,
                "n_agents": i,
                "params": params,
                "architecture": pool.architecture,
                "obs_layout": pool.layout,
                "env": pool.env,
                "task": pool.task,
                "reward": pool.reward,
                "final_score": pool.scores[kept].clone(),
                "replicas_available": pool.available,
                "top_k": k,  # the rule they were kept by (None: half)
                # the run folder and replica each came from (no machine's absolute paths)
                "origins": [[run_name(pool.origins[r][0]), int(pool.origins[r][1])] for r in kept.tolist()],
                # their places among the replicas trained, which label the cell intervals' bootstrap clusters:
                # the same labels as from the runs, so the same intervals
                "trained_index": pool.trained_index[kept].clone(),
            },
            path,
        )
        log(
            f"training size {i}: the {len(kept)} best of {pool.available} replicas "
            f"(scores {float(pool.scores[kept].min()):.1f}–{float(pool.scores[kept].max()):.1f}) -> "
            f"{path} ({path.stat().st_size / 1e3:.0f} kB)"
        )
        written.append(path)
    return written


def run_name(origin: str) -> str:
    """The run folder's name of a replica's origin: a final_networks.pt's folder, or the run a published
    file already names."""
    return Path(origin).parent.name if Path(origin).name == FINAL else origin


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m boxpush.evaluation.kept",
        description="Write the replicas a transfer matrix keeps, one kept_networks_n<i>.pt per training team size, "
        "for evaluate.py sources=[<out>].",
    )
    parser.add_argument("sources", nargs="+", help="run folders, sweep folders or summary.json files")
    parser.add_argument("--out", required=True, type=Path, help="folder the files go to")
    parser.add_argument(
        "--top-k", type=int, default=None, help="replicas kept per size (default: half, as evaluate.py)"
    )
    parser.add_argument("--rotation-weight", type=float, default=None, help="keep only runs trained with this C_r")
    parser.add_argument(
        "--dtype", choices=sorted(DTYPES), default="float16", help="parameter precision (default float16)"
    )
    args = parser.parse_args(argv)
    if args.top_k is not None and args.top_k < 1:
        parser.error(f"--top-k must be >= 1, got {args.top_k}")
    try:
        export_kept(args.sources, args.out, args.top_k, args.rotation_weight, args.dtype)
    except BoxpushError as exc:
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
