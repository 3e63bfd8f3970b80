"""Fig. 5's seven claims tested on a transfer matrix, with intervals over trained replicas.

    python -m boxpush.analysis.fig5_claims FIG5_DIR [--out FIG5_DIR/claims.json]

``FIG5_DIR`` is the folder ``scripts/reproduce_study.sh fig5-report`` writes: ``transfer/transfer.json`` (the
matrix at noise 0 and 0.1) and, optionally, ``noise_diagonal/n*/transfer.json`` (the diagonal's noise curve,
reported as a description). Writes every number and verdict to ``--out`` and prints them as a Markdown table.
The tests are the ones stated before the numbers in docs/reproduction.md ("Fig. 5 at the paper's schedule").

**Intervals over groups of cells.** Every statistic here is a fixed linear combination of cell means (a
mean over a group of cells, or a difference of two such means), each cell weighing the same. The unit of
replication is a kept replica, and the rows of the matrix (training sizes i) share no replica, so the
statistic's variance is the sum of one term per row. Each row's term comes from a cluster bootstrap of that
row alone (its kept replicas drawn with replacement, each with the episodes it played in every cell of the
row and at every noise level, as ``stats.cluster_bootstrap_ci`` does for one cell), scaled by K/(K − 1) for the
bootstrap's small-K bias. The interval is the statistic ± t_df · SE with Welch–Satterthwaite's df from the
per-row terms (K − 1 each): for one cell this is the method of the cell's interval in transfer.json (up to the
bootstrap's draws and that file's clipping to 0-100), and for equal episode counts it is the Welch t-interval
over replica means. Written here because no library bootstraps
clusters that are shared across several statistics.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from .inference import CONFIDENCE

RESAMPLES = 4_000


@dataclass(frozen=True)
class Matrix:
    """A transfer.json's cells and per-replica data as arrays; axes [noise, i, j] and [.., kept replica]."""

    noise: list[float]
    train_sizes: list[int]
    test_sizes: list[int]
    mean: np.ndarray  # [P, I, J] cell means over all test episodes
    replica_mean: np.ndarray  # [P, I, J, K] each kept replica's mean in a cell (NaN: not kept / no episode)
    replica_episodes: np.ndarray  # [I, J, K] episodes each kept replica played in a cell

    @classmethod
    def load(cls, path: Path) -> Matrix:
        data = json.loads(Path(path).read_text())
        if "replica_mean" not in data:
            raise ValueError(
                f"{path} has no per-replica cell means (written by an evaluate.py older than the "
                "replica-level intervals); evaluate the sources again"
            )
        p = data["protocol"]
        arr = lambda k, dt=np.float64: np.array(data[k], dtype=dt)  # JSON null (NaN) -> nan
        return cls(
            p["noise"],
            p["train_sizes"],
            p["test_sizes"],
            arr("mean"),
            arr("replica_mean"),
            arr("replica_episodes", np.int64),
        )

    def zeros(self) -> np.ndarray:
        """Weights of no cell: the start of a statistic."""
        return np.zeros(self.mean.shape)


def group(m: Matrix, cells, noise: int) -> np.ndarray | None:
    """Weights [P, I, J] of the mean over ``cells`` (pairs of sizes (i, j)) at noise index ``noise``; None when
    the matrix holds none of them (a size not trained or tested yet)."""
    w = m.zeros()
    pairs = [
        (m.train_sizes.index(i), m.test_sizes.index(j)) for i, j in cells if i in m.train_sizes and j in m.test_sizes
    ]
    if not pairs:
        return None
    for a, b in pairs:
        w[noise, a, b] += 1.0 / len(pairs)
    return w


def contrast(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    return None if a is None or b is None else a - b


def linear_ci(
    m: Matrix, weights: np.ndarray, confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
) -> dict:
    """The statistic Σ weights · cell means with its replica-level interval (the module's docstring)."""
    used = weights != 0
    point = float(np.sum(weights[used] * m.mean[used]))
    rng = np.random.default_rng(seed)
    var_terms, dfs = [], []
    for r in range(len(m.train_sizes)):
        w = weights[:, r]  # [P, J]
        if not np.any(w):
            continue
        count = m.replica_episodes[r].astype(np.float64)  # [J, K]
        kept = np.flatnonzero(count.sum(0) > 0)  # the row's kept replicas
        K = len(kept)
        if K < 2:
            return {"value": point, "ci95": (math.nan, math.nan), "se": math.nan, "df": math.nan}
        count = count[:, kept]
        total = np.nan_to_num(m.replica_mean[:, r][..., kept]) * count  # [P, J, K] score sums
        picks = rng.integers(K, size=(resamples, K))
        c = count[:, picks].sum(-1)  # [J, B]
        s = total[:, :, picks].sum(-1)  # [P, J, B]
        cell = np.divide(s, c, out=np.full(s.shape, np.nan), where=c > 0)
        contrib = np.einsum("pj,pjb->b", w, np.where(w[..., None] != 0, cell, 0.0))
        # a resample that drew only replicas without an episode in a weighted cell leaves it undefined (about
        # K·(1 − 1/K)^M per cell with M episodes: 1e-9 at M = 100); such resamples are left out
        contrib = contrib[np.isfinite(contrib)]
        if len(contrib) < resamples // 2:
            return {"value": point, "ci95": (math.nan, math.nan), "se": math.nan, "df": math.nan}
        var_terms.append(contrib.var(ddof=1) * K / (K - 1))
        dfs.append(K - 1)
    u = np.array(var_terms)
    se = float(np.sqrt(u.sum()))
    df = float(u.sum() ** 2 / np.sum(u**2 / np.array(dfs))) if u.sum() > 0 else float(max(dfs))
    half = stats.t.ppf(1 - (1 - confidence) / 2, df) * se
    return {"value": point, "ci95": (point - half, point + half), "se": se, "df": df}


def _sizes(sizes: list[int]) -> str:
    """1-8, or 1, 2, 5 when there are gaps."""
    contiguous = sizes == list(range(sizes[0], sizes[-1] + 1))
    return f"{sizes[0]}-{sizes[-1]}" if contiguous and len(sizes) > 2 else ", ".join(map(str, sizes))


def _tested(*stats) -> bool:
    """Every statistic exists (its cells are in the matrix) and has a finite interval."""
    return all(v is not None and all(math.isfinite(b) for b in v["ci95"]) for v in stats)


UNTESTED = "not tested (cells missing from the matrix, or an interval undefined)"


def claims(m: Matrix) -> list[dict]:
    """The seven claims, each with its numbers and a verdict by the test stated in docs/reproduction.md. The
    noise levels are found by value (0 and 0.1), not by position. Without every size 1-10 trained and
    tested, each verdict is marked "incomplete" with the sizes it rests on."""
    I, J = m.train_sizes, m.test_sizes
    full = set(range(1, 11)) <= set(I) and set(range(1, 11)) <= set(J)
    if 0.0 not in m.noise:
        raise ValueError(f"the matrix has no noise-0 level (noise {m.noise}); the claims are stated at noise 0")
    k0 = m.noise.index(0.0)
    k1 = m.noise.index(0.1) if 0.1 in m.noise else None
    ci = lambda w: None if w is None else linear_ci(m, w)
    out = []

    def add(claim, test, numbers, verdict):
        if not full and not verdict.startswith("not tested"):
            verdict = f"incomplete ({verdict} on trained sizes {_sizes(I)})"
        out.append({"claim": claim, "test": test, "numbers": numbers, "verdict": verdict})

    diag = {i: ci(group(m, [(i, i)], k0)) for i in I if i in J}
    reach = [i for i, d in diag.items() if d["ci95"][1] >= 90]
    verdict = (
        UNTESTED
        if not diag or not _tested(*diag.values())
        else "holds"
        if len(reach) == len(diag)
        else "partly"
        if 2 * len(reach) >= len(diag)
        else "does not hold"
    )
    add(
        "same-size score N_i^i above 90",
        "interval of every diagonal cell reaches 90 (partly: at least half)",
        {"diagonal": diag, "reaching_90": reach},
        verdict,
    )

    rise = ci(contrast(group(m, [(i, i) for i in range(5, 11)], k0), group(m, [(i, i) for i in range(1, 5)], k0)))
    plateau = [diag[i]["value"] for i in range(5, 11) if i in diag]
    spread = max(plateau) - min(plateau) if plateau else math.nan
    verdict = UNTESTED if not _tested(rise) else "holds" if rise["ci95"][0] > 0 and spread < 10 else "does not hold"
    add(
        "N_i^i rises with i and plateaus from about i = 5",
        "mean(i = 5-10) - mean(i = 1-4) on the diagonal, interval above 0; diagonal over i = 5-10 within 10 points",
        {"rise": rise, "plateau_spread": spread},
        verdict,
    )

    up = lambda rows, k=k0: group(m, [(i, j) for i in rows for j in J if j > i], k)
    gap = m.zeros()  # mean over the upward cells of i >= 4 of N_i^j - N_i^i
    pairs = [(i, j) for i in I if i >= 4 and i in J for j in J if j > i]
    for i, j in pairs:
        gap[k0, I.index(i), J.index(j)] += 1 / len(pairs)
        gap[k0, I.index(i), J.index(i)] -= 1 / len(pairs)
    up_vs_diag = ci(gap) if pairs else None
    up_vs_small = ci(contrast(up(range(4, 11)), up((1, 2))))
    if not _tested(up_vs_diag, up_vs_small):
        verdict = UNTESTED
    else:
        near_diag, above_small = up_vs_diag["ci95"][0] > -10, up_vs_small["ci95"][0] > 0
        verdict = (
            "holds"
            if near_diag and above_small
            else "does not hold ("
            + (
                "only the first half holds"
                if near_diag
                else "only the second half holds"
                if above_small
                else "neither half holds"
            )
            + ")"
        )
    add(
        "upward transfer (j > i) stays high when i >= 4; i = 1, 2 barely scale up",
        "upward cells of i >= 4 minus their own diagonal, interval above -10; upward mean of i >= 4 minus that "
        "of i <= 2, interval above 0",
        {
            "upward_i_ge_4": ci(up(range(4, 11))),
            "upward_i_le_2": ci(up((1, 2))),
            "upward_i_ge_4_minus_own_diagonal": up_vs_diag,
            "upward_i_ge_4_minus_i_le_2": up_vs_small,
        },
        verdict,
    )

    down = lambda rows, k=k0: group(m, [(i, j) for i in rows for j in J if j < i], k)
    d = ci(contrast(down(range(6, 11)), down(range(2, 5))))
    add(
        "downward transfer (j < i) holds for i = 5-10, weaker for i = 2-5",
        "downward mean of i = 6-10 minus that of i = 2-4 (disjoint groups), interval above 0",
        {"downward_i_6_10": ci(down(range(6, 11))), "downward_i_2_4": ci(down(range(2, 5))), "difference": d},
        UNTESTED if not _tested(d) else "holds" if d["ci95"][0] > 0 else "does not hold",
    )

    levels = {0.0: k0} if k1 is None else {0.0: k0, 0.1: k1}
    ud = {f"noise {p:g}": ci(contrast(up(I, k), down(I, k))) for p, k in levels.items()}
    verdict = (
        "not tested (no noise-0.1 level)"
        if k1 is None
        else UNTESTED
        if not _tested(*ud.values())
        else "holds"
        if all(v["ci95"][0] > 0 for v in ud.values())
        else "does not hold"
    )
    add(
        "upward beats downward",
        "upward mean minus downward mean, interval above 0 at noise 0 and 0.1",
        {"upward_minus_downward": ud},
        verdict,
    )

    if k1 is None:
        rho, verdict = None, "not tested (no noise-0.1 level)"
    else:
        drop = np.nanmean(m.mean[k0] - m.mean[k1], axis=1)  # each row's mean drop over its test sizes
        test = stats.spearmanr(I, drop)
        rho = {
            "drop_by_i": {i: float(x) for i, x in zip(I, drop)},
            "rho": float(test.statistic),
            "p": float(test.pvalue),
        }
        verdict = (
            UNTESTED
            if len(I) < 3 or not math.isfinite(rho["p"])
            else "holds"
            if rho["rho"] < 0 and rho["p"] < 0.05
            else "does not hold"
        )
    add(
        "larger teams resist random actions better",
        "Spearman rho of i with each row's mean drop from noise 0 to 0.1: negative at p < 0.05",
        {"spearman": rho},
        verdict,
    )

    small = lambda rows: group(m, [(i, j) for i in rows for j in J if j <= 2], k0)
    t = ci(contrast(small(range(8, 11)), small(range(3, 8))))
    add(
        '"too many agents" transfer poorly to small teams',
        "cells of i >= 8 at j <= 2 minus those of i = 3-7 at j <= 2, interval below 0",
        {"i_ge_8_at_j_le_2": ci(small(range(8, 11))), "i_3_7_at_j_le_2": ci(small(range(3, 8))), "difference": t},
        UNTESTED if not _tested(t) else "holds" if t["ci95"][1] < 0 else "does not hold",
    )
    return out


def noise_curve(folder: Path) -> dict:
    """The diagonal's noise curve: per size i, N_i^i with its interval at each noise level."""
    curve = {}
    for path in sorted(folder.glob("n*/transfer.json"), key=lambda p: int(p.parent.name[1:])):
        m = Matrix.load(path)
        (i,) = m.train_sizes
        if i not in m.test_sizes:
            raise ValueError(f"{path}: the diagonal's noise curve needs test size {i}, the file has {m.test_sizes}")
        curve[i] = {f"{p:g}": linear_ci(m, group(m, [(i, i)], k)) for k, p in enumerate(m.noise)}
    return curve


def fmt(v: dict | None) -> str:
    if v is None:
        return "n/a"
    lo, hi = v["ci95"]
    return f"{v['value']:.1f} ({lo:.1f} to {hi:.1f})"


def markdown(results: list[dict]) -> str:
    lines = ["| claim | test | numbers (95 % interval over kept replicas) | verdict |", "|---|---|---|---|"]
    for r in results:
        nums = []
        for k, v in r["numbers"].items():
            if isinstance(v, dict) and "value" in v:
                nums.append(f"{k}: {fmt(v)}")
            elif k == "diagonal":
                nums.append("diagonal: " + ", ".join(f"{i}: {fmt(c)}" for i, c in v.items()))
            elif k == "upward_minus_downward":
                nums.append("; ".join(f"{p}: {fmt(c)}" for p, c in v.items()))
            elif k == "spearman" and v:
                nums.append(
                    f"drop by i: {', '.join(f'{i}: {d:.1f}' for i, d in v['drop_by_i'].items())}; "
                    f"rho = {v['rho']:.2f}, p = {v['p']:.3f}"
                )
            elif isinstance(v, float):
                nums.append(f"{k}: {v:.1f}")
            elif isinstance(v, list):
                nums.append(f"{k}: {v}")
        lines.append(f"| {r['claim']} | {r['test']} | {'; '.join(nums)} | {r['verdict']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m boxpush.analysis.fig5_claims",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("folder", type=Path, help="the fig5-report folder (transfer/, noise_diagonal/)")
    ap.add_argument("--out", type=Path, default=None, help="JSON of every number (default: FOLDER/claims.json)")
    args = ap.parse_args(argv)
    try:
        m = Matrix.load(args.folder / "transfer" / "transfer.json")
        results = claims(m)
        curve = noise_curve(args.folder / "noise_diagonal") if (args.folder / "noise_diagonal").is_dir() else {}
    except (FileNotFoundError, ValueError, KeyError) as exc:
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    out = args.out or args.folder / "claims.json"
    out.write_text(
        json.dumps(
            {"train_sizes": m.train_sizes, "claims": results, "diagonal_noise_curve": curve}, indent=1, default=float
        )
        + "\n"
    )
    print(markdown(results))
    if curve:
        print("\ndiagonal under random actions (N_i^i, noise: value (interval)):")
        for i, c in curve.items():
            print(f"  i = {i}: " + ", ".join(f"{p}: {fmt(v)}" for p, v in c.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
