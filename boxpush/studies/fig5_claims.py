"""Fig. 5's seven claims tested on a transfer matrix, with intervals over trained replicas.

    python -m boxpush.studies.fig5_claims FIG5_DIR [--out FIG5_DIR/claims.json]

``FIG5_DIR`` is the folder ``scripts/reproduce_study.sh fig5-report`` writes: ``transfer/transfer.json`` (the
matrix at noise 0 and 0.1) and, optionally, ``noise_diagonal/n*/transfer.json`` (the diagonal's noise curve,
reported as a description). Writes every number and verdict to ``--out`` and prints them as a Markdown table.
The tests are the amended ones stated in docs/reproduction.md ("Fig. 5 at the paper's schedule"):
one primary test per claim, read from Bonferroni intervals over the seven (``FAMILY_CONFIDENCE``).

**Intervals over groups of cells.** Every statistic here is a fixed linear combination of cell means (a
mean over a group of cells, or a difference of two such means), each cell weighing the same. The unit of
replication is a kept replica, and the rows of the matrix (training sizes i) share no replica, so the
statistic's variance is the sum of one term per row. Each row's term comes from a cluster bootstrap of that
row alone (its kept replicas drawn with replacement, each with the episodes it played in every cell of the
row and at every noise level: ``stats.cluster_bootstrap_variance``, which ``stats.cluster_bootstrap_ci`` uses
for one cell), scaled by K/(K − 1) for the bootstrap's small-K bias. The interval is the statistic ± t_df · SE with Welch–Satterthwaite's df from the
per-row terms (K − 1 each): for one cell this is the method of the cell's interval in transfer.json (up to the
bootstrap's draws and that file's clipping to 0-100), and for equal episode counts it is the Welch t-interval
over replica means. (No library bootstraps clusters shared by several cells; hence ``boxpush/stats.py``.)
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

from ..stats import CONFIDENCE, cluster_bootstrap_variance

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


def row_terms(m: Matrix, weights: np.ndarray, rng: np.random.Generator, resamples: int = RESAMPLES):
    """The point value of Σ weights · cell means, and each row's variance term and degrees of freedom (K − 1)
    (the module's docstring); None for the terms when a weighted row has fewer than 2 kept replicas or no
    finite variance."""
    used = weights != 0
    point = float(np.sum(weights[used] * m.mean[used]))
    var_terms, dfs = [], []
    for r in range(len(m.train_sizes)):
        w = weights[:, r]  # [P, J]
        if not np.any(w):
            continue
        count = m.replica_episodes[r].astype(np.float64)  # [J, K]
        kept = np.flatnonzero(count.sum(0) > 0)  # the row's kept replicas
        K = len(kept)
        if K < 2:
            return point, None
        count = count[:, kept]
        total = np.nan_to_num(m.replica_mean[:, r][..., kept]) * count  # [P, J, K] score sums
        var = cluster_bootstrap_variance(count, total, w, resamples, rng)
        if not math.isfinite(var):
            return point, None
        var_terms.append(var)
        dfs.append(K - 1)
    return point, (var_terms, dfs)


def t_interval(point: float, terms, confidence: float = CONFIDENCE) -> dict:
    """``point`` ± t_df · SE from independent variance terms and their dfs (Welch–Satterthwaite's df)."""
    if terms is None:
        return {"value": point, "ci95": (math.nan, math.nan), "se": math.nan, "df": math.nan}
    u, dfs = np.array(terms[0]), np.array(terms[1])
    se = float(np.sqrt(u.sum()))
    df = float(u.sum() ** 2 / np.sum(u**2 / dfs)) if u.sum() > 0 else float(max(dfs))
    half = stats.t.ppf(1 - (1 - confidence) / 2, df) * se
    return {"value": point, "ci95": (point - half, point + half), "se": se, "df": df}


def linear_ci(
    m: Matrix, weights: np.ndarray, confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
) -> dict:
    """The statistic Σ weights · cell means with its replica-level interval (the module's docstring)."""
    return t_interval(*row_terms(m, weights, np.random.default_rng(seed), resamples), confidence)


def difference_ci(
    a: tuple[Matrix, np.ndarray],
    b: tuple[Matrix, np.ndarray],
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> dict:
    """Statistic a minus statistic b, each ``(matrix, weights)``, from two matrices that share no replica (two
    studies): the variance is the sum of both matrices' row terms, with Welch–Satterthwaite's df over them."""
    rng = np.random.default_rng(seed)
    (pa, ta), (pb, tb) = row_terms(*a, rng, resamples), row_terms(*b, rng, resamples)
    terms = None if ta is None or tb is None else (ta[0] + tb[0], ta[1] + tb[1])
    return t_interval(pa - pb, terms, confidence)


def _sizes(sizes: list[int]) -> str:
    """1-8, or 1, 2, 5 when there are gaps."""
    contiguous = sizes == list(range(sizes[0], sizes[-1] + 1))
    return f"{sizes[0]}-{sizes[-1]}" if contiguous and len(sizes) > 2 else ", ".join(map(str, sizes))


def _tested(*stats) -> bool:
    """Every statistic exists (its cells are in the matrix) and has a finite interval."""
    return all(v is not None and all(math.isfinite(b) for b in v["ci95"]) for v in stats)


HOLDS, FAILS, OPEN = "holds", "does not hold", "not established"
UNTESTED = "not tested (cells missing from the matrix, or an interval undefined)"
# The seven primary tests (docs/reproduction.md, as amended) share one family: each is decided on
# its Bonferroni interval, at 1 - 0.05/7, so that the chance of any false "holds" or "does not hold" among
# them is at most 5 %. The 95 % intervals are reported beside them.
PRIMARY = 7
FAMILY_CONFIDENCE = 1 - (1 - CONFIDENCE) / PRIMARY


def interval_at(v: dict, confidence: float) -> tuple[float, float]:
    """``v``'s interval at another level, from the same SE and df as its 95 % interval."""
    half = stats.t.ppf(1 - (1 - confidence) / 2, v["df"]) * v["se"]
    return (v["value"] - half, v["value"] + half)


def family_interval(v: dict) -> tuple[float, float]:
    """``v``'s interval at the family's Bonferroni level."""
    return interval_at(v, FAMILY_CONFIDENCE)


def directional(v: dict, sign: int = 1, margin: float | None = None) -> str:
    """The outcome of "``sign`` · effect > 0" on ``v``'s family interval: holds if the interval lies beyond 0
    in that direction; does not hold if it lies on the other side, or inside (−margin, +margin) (no effect of
    that size, by two one-sided tests); not established otherwise."""
    lo, hi = sorted(sign * b for b in family_interval(v))
    if lo > 0:
        return HOLDS
    if hi < 0 or (margin is not None and -margin < lo and hi < margin):
        return FAILS
    return OPEN


def equivalent(v: dict, margin: float) -> str:
    """The outcome of "|effect| < margin" (two one-sided tests on the family interval): holds if the
    interval lies inside (−margin, +margin), does not hold if it lies wholly outside, else not established."""
    lo, hi = family_interval(v)
    if -margin < lo and hi < margin:
        return HOLDS
    if hi < -margin or lo > margin:
        return FAILS
    return OPEN


def every(*outcomes: str) -> str:
    """A claim of several parts: holds if each part holds, does not hold if any part does not."""
    return HOLDS if all(o == HOLDS for o in outcomes) else FAILS if FAILS in outcomes else OPEN


def with_family(v: dict | None) -> dict | None:
    return None if v is None else {**v, "ci_family": family_interval(v)}


def slope_weights(m: Matrix, sizes: list[int], k_from: int, k_to: int) -> np.ndarray | None:
    """Weights of the least-squares slope, over ``sizes``, of each diagonal cell's drop from noise index
    ``k_from`` to ``k_to`` (points per agent): a linear combination of cells like every statistic here."""
    sizes = [i for i in sizes if i in m.train_sizes and i in m.test_sizes]
    if len(sizes) < 3:
        return None
    x = np.array(sizes, float)
    c = (x - x.mean()) / np.sum((x - x.mean()) ** 2)
    w = m.zeros()
    for ci_, i in zip(c, sizes):
        a, b = m.train_sizes.index(i), m.test_sizes.index(i)
        w[k_from, a, b] += ci_
        w[k_to, a, b] -= ci_
    return w


def transfer_model_weights(m: Matrix, noise: int) -> dict[str, np.ndarray] | None:
    """Weights of each coefficient of a least-squares model of the transfer cells (exploratory): N_i^j over
    the cells j != i, each weighing the same, on direction (upward: j > i), distance |i - j|, their
    interaction, and the training size i, with distance and i centred on their means over those cells.
    (The test size j = i ± |i - j| is fixed by the others, so it cannot enter as well.) Least squares with a
    fixed design is a linear map of the cell means, so each coefficient gets ``linear_ci``'s replica-level
    interval like every statistic here. None when the cells do not determine the model."""
    cells = [
        (a, b, i, j)
        for a, i in enumerate(m.train_sizes)
        for b, j in enumerate(m.test_sizes)
        if i != j and np.isfinite(m.mean[noise, a, b])
    ]
    if not cells:
        return None
    up = np.array([j > i for _, _, i, j in cells], float)
    dist = np.array([abs(i - j) for _, _, i, j in cells], float)
    size = np.array([i for _, _, i, _ in cells], float)
    dist, size = dist - dist.mean(), size - size.mean()
    X = np.column_stack([np.ones(len(cells)), up, dist, up * dist, size])
    if np.linalg.matrix_rank(X) < X.shape[1]:
        return None
    H = np.linalg.pinv(X)  # [coefficients, cells]: beta = H @ cell means
    names = (
        "model: downward cell at the mean distance and mean i",
        "model: upward minus downward at the mean distance |i - j| and equal i",
        "model: per unit of distance |i - j| (downward)",
        "model: upward's extra change per unit of distance",
        "model: per added training agent i (at equal direction and distance)",
    )
    out = {}
    for name, h in zip(names, H):
        w = m.zeros()
        for (a, b, _, _), x in zip(cells, h):
            w[noise, a, b] = x
        out[name] = w
    return out


CLAIM_1 = "same-size score N_i^i above 90"
CLAIM_1_TEST = "every diagonal cell's family interval above 90 (does not hold: one wholly below 90)"


def diagonal_above_90(m: Matrix) -> tuple[str, str, dict, str]:
    """Claim 1 on the diagonal cells at noise 0 of ``m``: the claim, its test, its numbers (each N_i^i with its
    95 % and family intervals, and the sizes whose family lower bound is above 90) and its outcome, an
    intersection-union test: holds if every cell's family interval lies above 90, does not hold if one lies
    wholly below."""
    k0 = m.noise.index(0.0)
    diag = {i: with_family(linear_ci(m, group(m, [(i, i)], k0))) for i in m.train_sizes if i in m.test_sizes}
    if not diag or not _tested(*diag.values()):
        verdict = UNTESTED
    else:
        verdict = every(*(directional({**d, "value": d["value"] - 90}) for d in diag.values()))
    above = [i for i, d in diag.items() if d["ci_family"][0] > 90]
    return CLAIM_1, CLAIM_1_TEST, {"diagonal": diag, "lower_bound_above_90": above}, verdict


def claims(m: Matrix, diagonal: Matrix | None = None) -> list[dict]:
    """The seven claims, each with its numbers and an outcome by the primary test stated in
    docs/reproduction.md (as amended): holds, does not hold, or not established, on the family's
    Bonferroni interval. ``diagonal``: the diagonal under more random actions (:func:`diagonal_matrix`), where
    the noise claim is tested (at 0.3). The noise levels are found by value, not by position. Without every
    size 1-10 trained and tested, each outcome is marked "incomplete" with the sizes it rests on."""
    I, J = m.train_sizes, m.test_sizes
    full = set(range(1, 11)) <= set(I) and set(range(1, 11)) <= set(J)
    if 0.0 not in m.noise:
        raise ValueError(f"the matrix has no noise-0 level (noise {m.noise}); the claims are stated at noise 0")
    k0 = m.noise.index(0.0)
    k1 = m.noise.index(0.1) if 0.1 in m.noise else None
    ci = lambda w, mat=m: None if w is None else with_family(linear_ci(mat, w))
    out = []

    def add(claim, test, numbers, verdict, exploratory=None):
        if not full and not verdict.startswith("not tested"):
            verdict = f"incomplete ({verdict} on trained sizes {_sizes(I)})"
        out.append(
            {"claim": claim, "test": test, "numbers": numbers, "verdict": verdict, "exploratory": exploratory or {}}
        )

    # 1. every diagonal cell above 90 (an intersection-union test: each cell on its own interval)
    add(*diagonal_above_90(m))

    # 2. a rise from i = 1-4 to i = 5-10, and a plateau from i = 5 on
    rise = ci(contrast(group(m, [(i, i) for i in range(5, 11)], k0), group(m, [(i, i) for i in range(1, 5)], k0)))
    plateau = ci(contrast(group(m, [(i, i) for i in range(8, 11)], k0), group(m, [(i, i) for i in range(5, 8)], k0)))
    add(
        "N_i^i rises with i and plateaus from about i = 5",
        "mean(i = 5-10) - mean(i = 1-4) on the diagonal above 0 (does not hold: below 0, or within ±5); and "
        "mean(i = 8-10) - mean(i = 5-7) within ±5",
        {"rise": rise, "plateau_8_10_minus_5_7": plateau},
        UNTESTED if not _tested(rise, plateau) else every(directional(rise, margin=5), equivalent(plateau, 5)),
    )

    # 3. upward transfer: rows i >= 4 within 10 of their diagonal; rows i >= 4 above rows i <= 2
    up = lambda rows, k=k0: group(m, [(i, j) for i in rows for j in J if j > i], k)

    def gap_to_diagonal(rows):  # the mean over the upward cells of ``rows`` of N_i^j - N_i^i
        w = m.zeros()
        pairs = [(i, j) for i in I if i in rows and i in J for j in J if j > i]
        for i, j in pairs:
            w[k0, I.index(i), J.index(j)] += 1 / len(pairs)
            w[k0, I.index(i), J.index(i)] -= 1 / len(pairs)
        return w if pairs else None

    up_vs_diag = ci(gap_to_diagonal(range(4, 11)))
    up_vs_small = ci(contrast(up(range(4, 11)), up((1, 2))))
    add(
        "upward transfer (j > i) stays high when i >= 4; i = 1, 2 barely scale up",
        "upward cells of i >= 4 minus their own diagonal within ±10 (two one-sided tests); upward mean of "
        "i >= 4 minus that of i <= 2 above 0 (does not hold: below 0, or within ±5)",
        {
            "upward_i_ge_4": ci(up(range(4, 11))),
            "upward_i_le_2": ci(up((1, 2))),
            "upward_i_ge_4_minus_own_diagonal": up_vs_diag,
            "upward_i_ge_4_minus_i_le_2": up_vs_small,
        },
        UNTESTED
        if not _tested(up_vs_diag, up_vs_small)
        else every(equivalent(up_vs_diag, 10), directional(up_vs_small, margin=5)),
        {f"row {i}: upward minus own diagonal": ci(gap_to_diagonal([i])) for i in I if 4 <= i < max(J)},
    )

    # 4. downward transfer better for i = 6-10 than for i = 2-4
    down = lambda rows, k=k0, cols=J: group(m, [(i, j) for i in rows for j in cols if j < i], k)
    d = ci(contrast(down(range(6, 11)), down(range(2, 5))))
    matched = ci(contrast(down(range(6, 11), cols=(1, 2, 3)), down(range(2, 5), cols=(1, 2, 3))))
    add(
        "downward transfer (j < i) holds for i = 5-10, weaker for i = 2-5",
        "downward mean of i = 6-10 minus that of i = 2-4 (disjoint groups) above 0 (does not hold: below 0, "
        "or within ±5)",
        {"downward_i_6_10": ci(down(range(6, 11))), "downward_i_2_4": ci(down(range(2, 5))), "difference": d},
        UNTESTED if not _tested(d) else directional(d, margin=5),
        {"the same, both groups at j = 1-3 only (matched test sizes)": matched},
    )

    # 5. upward beats downward (primary at noise 0; at 0.1 reported)
    ud = {f"noise {p:g}": ci(contrast(up(I, k), down(I, k))) for p, k in {0.0: k0, 0.1: k1}.items() if k is not None}
    add(
        "upward beats downward",
        "upward mean minus downward mean at noise 0 above 0 (does not hold: below 0, or within ±5)",
        {"upward_minus_downward": ud},
        UNTESTED if not _tested(ud["noise 0"]) else directional(ud["noise 0"], margin=5),
        {
            **{
                f"row {i}: upward minus downward": ci(contrast(up([i]), down([i])))
                for i in I
                if any(j > i for j in J) and any(j < i for j in J)
            },
            **{name: ci(w) for name, w in (transfer_model_weights(m, k0) or {}).items()},
        },
    )

    # 6. larger teams resist random actions better: tested where the noise moves scores, at 30 %
    if diagonal is None or 0.3 not in diagonal.noise or 0.0 not in diagonal.noise:
        slope, verdict = None, "not tested (no diagonal at noise 0 and 0.3)"
    else:
        slope = ci(slope_weights(diagonal, I, diagonal.noise.index(0.0), diagonal.noise.index(0.3)), diagonal)
        verdict = UNTESTED if not _tested(slope) else directional(slope, sign=-1, margin=0.5)
    spearman = None
    if k1 is not None and len(I) >= 3:
        drop = np.nanmean(m.mean[k0] - m.mean[k1], axis=1)  # each row's mean drop over its test sizes
        test = stats.spearmanr(I, drop)
        spearman = {
            "drop_by_i": {i: float(x) for i, x in zip(I, drop)},
            "rho": float(test.statistic),
            "p": float(test.pvalue),
        }
    add(
        "larger teams resist random actions better",
        "slope over i of N_i^i's drop from noise 0 to 0.3 (points per agent) below 0 (does not hold: above 0, "
        "or within ±0.5)",
        {"drop_0_to_0.3_slope": slope},
        verdict,
        {"Spearman rho of i with each row's mean drop from noise 0 to 0.1 (row means as exact)": spearman},
    )

    # 7. "too many agents" at small teams
    small = lambda rows: group(m, [(i, j) for i in rows for j in J if j <= 2], k0)
    t = ci(contrast(small(range(8, 11)), small(range(3, 8))))
    add(
        '"too many agents" transfer poorly to small teams',
        "cells of i >= 8 at j <= 2 minus those of i = 3-7 at j <= 2 below 0 (does not hold: above 0, or within ±5)",
        {"i_ge_8_at_j_le_2": ci(small(range(8, 11))), "i_3_7_at_j_le_2": ci(small(range(3, 8))), "difference": t},
        UNTESTED if not _tested(t) else directional(t, sign=-1, margin=5),
        {
            f"row {i} at j <= 2 minus rows 3-7": ci(contrast(small([i]), small(range(3, 8))))
            for i in (8, 9, 10)
            if i in I
        },
    )
    assert len(out) == PRIMARY
    return out


def diagonal_matrix(folder: Path) -> Matrix | None:
    """The diagonal under random actions (``noise_diagonal/n<i>/transfer.json``, one size each) as one Matrix
    whose off-diagonal cells are empty; None if the folder holds none."""
    paths = sorted(folder.glob("n*/transfer.json"), key=lambda p: int(p.parent.name[1:]))
    if not paths:
        return None
    parts = [Matrix.load(p) for p in paths]
    noise = parts[0].noise
    sizes = []
    for path, part in zip(paths, parts):
        (i,) = part.train_sizes
        if part.test_sizes != [i] or part.noise != noise:
            raise ValueError(f"{path}: a diagonal file holds test size {i} alone at noise {noise}")
        sizes.append(i)
    P, n, K = len(noise), len(sizes), max(part.replica_mean.shape[-1] for part in parts)
    mean = np.full((P, n, n), np.nan)
    replica_mean = np.full((P, n, n, K), np.nan)
    episodes = np.zeros((n, n, K), dtype=np.int64)
    for a, part in enumerate(parts):
        k = part.replica_mean.shape[-1]
        mean[:, a, a] = part.mean[:, 0, 0]
        replica_mean[:, a, a, :k] = part.replica_mean[:, 0, 0]
        episodes[a, a, :k] = part.replica_episodes[0, 0]
    return Matrix(noise, sizes, sizes, mean, replica_mean, episodes)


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
    family = f"; family {v['ci_family'][0]:.1f} to {v['ci_family'][1]:.1f}" if "ci_family" in v else ""
    return f"{v['value']:.1f} ({lo:.1f} to {hi:.1f}{family})"


def markdown(results: list[dict]) -> str:
    lines = [
        "| claim | primary test | numbers (95 % interval over kept replicas; family: the Bonferroni interval "
        "the outcome is read from) | outcome |",
        "|---|---|---|---|",
    ]
    for r in results:
        nums = []
        for k, v in r["numbers"].items():
            if isinstance(v, dict) and "value" in v:
                nums.append(f"{k}: {fmt(v)}")
            elif k == "diagonal":
                nums.append("diagonal: " + ", ".join(f"{i}: {fmt(c)}" for i, c in v.items()))
            elif k == "upward_minus_downward":
                nums.append("; ".join(f"{p}: {fmt(c)}" for p, c in v.items()))
            elif isinstance(v, float):
                nums.append(f"{k}: {v:.1f}")
            elif isinstance(v, list):
                nums.append(f"{k}: {v}")
        lines.append(f"| {r['claim']} | {r['test']} | {'; '.join(nums)} | {r['verdict']} |")
    explored = [(r["claim"], k, v) for r in results for k, v in r["exploratory"].items() if v is not None]
    if explored:
        lines += ["", "Exploratory (no outcome; 95 % intervals):"]
        for claim, k, v in explored:
            if isinstance(v, dict) and "rho" in v:
                drops = ", ".join(f"{i}: {d:.1f}" for i, d in v["drop_by_i"].items())
                lines.append(f"- {claim}: {k}: drop by i {drops}; rho = {v['rho']:.2f}, p = {v['p']:.3f}")
            else:
                lines.append(f"- {claim}: {k}: {fmt({x: y for x, y in v.items() if x != 'ci_family'})}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m boxpush.studies.fig5_claims",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("folder", type=Path, help="the fig5-report folder (transfer/, noise_diagonal/)")
    ap.add_argument("--out", type=Path, default=None, help="JSON of every number (default: FOLDER/claims.json)")
    args = ap.parse_args(argv)
    try:
        m = Matrix.load(args.folder / "transfer" / "transfer.json")
        has_diagonal = (args.folder / "noise_diagonal").is_dir()
        results = claims(m, diagonal_matrix(args.folder / "noise_diagonal") if has_diagonal else None)
        curve = noise_curve(args.folder / "noise_diagonal") if has_diagonal else {}
    except (OSError, ValueError, KeyError, TypeError) as exc:  # a missing or malformed file
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    out = args.out or args.folder / "claims.json"
    payload = {
        "train_sizes": m.train_sizes,
        "family_confidence": FAMILY_CONFIDENCE,
        "claims": results,
        "diagonal_noise_curve": curve,
    }
    try:
        out.write_text(json.dumps(payload, indent=1, default=float) + "\n")
    except OSError as exc:
        print(f"boxpush: error: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(markdown(results))
    if curve:
        print("\ndiagonal under random actions (N_i^i, noise: value (interval)):")
        for i, c in curve.items():
            print(f"  i = {i}: " + ", ".join(f"{p}: {fmt(v)}" for p, v in c.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
