"""Fig. 4: learning curves from the per-episode records (``episodes.csv``) of one or more runs.

A curve is, per training episode e, the mean over replicas of each replica's reward smoothed over a
trailing window of ``window`` episodes (episodes e − window + 1 … e; shorter at the start), with the
standard error of that mean across replicas as the band (or a 95 % bootstrap interval of the mean with
``ci="bootstrap"``, scipy.stats.bootstrap). Panels, as in the paper:

(a) cumulative reward with R_rot; (b) R_rot alone; (c) cumulative reward minus R_rot; (d) cumulative reward
of runs trained without R_rot. (c) and (d) share their y axis so the ablation reads at a glance.
"""

from __future__ import annotations

import csv
import json
import lzma
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from ..stats import CONFIDENCE, mean_and_se  # noqa: E402
from ..training.layout import ARCHIVED_EPISODES_FILE, EPISODES_FILE, RESULT_FILE  # noqa: E402


def read_records(run_dir: Path) -> dict[str, np.ndarray]:
    """Per-replica arrays ``[R, E]`` of every column of ``episodes.csv`` (E = the shortest replica's count), or
    of an archived run's ``episodes.csv.xz`` (``analysis.archive``), whose columns left out are NaN."""
    from ..training.logging import ADDED_LATER, COLUMNS, archived_layout, known_layout

    path = episodes_path(run_dir)
    archived = path.name == ARCHIVED_EPISODES_FILE
    try:
        with lzma.open(path, "rt", newline="") if archived else open(path, newline="") as f:
            reader = csv.DictReader(f)
            header = tuple(reader.fieldnames or ())
            missing = [c for c in COLUMNS if c not in header]
            if not (archived_layout(header) if archived else known_layout(header)):
                raise ValueError("its header is not that of boxpush episode records")
            rows = list(reader)
            for r in rows:  # an older run's file: the columns added since, as that run would have had them
                for c in missing:  # (an archive: the columns it leaves out, unknown)
                    r[c] = "nan" if archived else r[ADDED_LATER[c]] if ADDED_LATER[c] in COLUMNS else ADDED_LATER[c]
        if not rows:
            raise ValueError(f"{path} holds no episodes yet")
        replicas = sorted({int(r["replica"]) for r in rows})
        per = {rep: [r for r in rows if int(r["replica"]) == rep] for rep in replicas}
        E = min(len(v) for v in per.values())
        cols = [c for c in rows[0] if c != "replica"]
        out = {
            c: np.array(
                [[float(r[c]) for r in sorted(per[rep], key=lambda r: int(r["episode"]))[:E]] for rep in replicas]
            )
            for c in cols
        }
    # cut short, NUL bytes, a foreign file; an archive cut short (EOFError) or not LZMA at all (LZMAError)
    except (csv.Error, UnicodeDecodeError, TypeError, ValueError, EOFError, lzma.LZMAError) as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ValueError(f"{path} is not readable episode records ({str(exc).splitlines()[0][:200]})") from None
    return out


def episodes_path(run_dir: Path) -> Path:
    """A run folder's episode records: ``episodes.csv``, else its archived copy."""
    run_dir = Path(run_dir)
    for name in (EPISODES_FILE, ARCHIVED_EPISODES_FILE):
        if (run_dir / name).exists():
            return run_dir / name
    raise FileNotFoundError(f"no episode records at {run_dir / EPISODES_FILE}")


def run_info(run_dir: Path) -> dict:
    """Team size and rotation weight of a run: from its own run.json (Hydra rewrites .hydra/ at every start,
    also a refused one), else its result, else (runs older than run.json) the resolved config."""
    from ..training.run_folder import read_run_file

    run_dir = Path(run_dir)
    run = read_run_file(run_dir)
    if run is not None:
        cfg = run["config"]
        return {
            "n_agents": int(cfg["env"]["n_agents"]),
            "rotation": float(cfg["reward"]["rotation"]),
            "name": str(run_dir.name),
            "algo": str(cfg["algo"].get("name", "iql")),
        }  # runs from before VDN/QMIX have no algo.name: IQL
    if (run_dir / RESULT_FILE).exists():
        result = json.loads((run_dir / RESULT_FILE).read_text())
        return {"n_agents": result["n_agents"], "rotation": result["reward_rotation"], "name": str(run_dir.name)}
    cfg_path = run_dir / ".hydra" / "config.yaml"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{run_dir} holds no run.json, result.json or .hydra/config.yaml to tell its team size")
    if cfg_path.exists():
        cfg = OmegaConf.load(cfg_path)
        return {"n_agents": int(cfg.env.n_agents), "rotation": float(cfg.reward.rotation), "name": str(run_dir.name)}
    result = json.loads((run_dir / RESULT_FILE).read_text())
    return {"n_agents": result["n_agents"], "rotation": result["reward_rotation"], "name": str(run_dir.name)}


def smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average along the last axis (the first window − 1 points average what exists)."""
    c = np.cumsum(x, axis=-1)
    out = c.copy()
    out[..., window:] = c[..., window:] - c[..., :-window]
    counts = np.minimum(np.arange(1, x.shape[-1] + 1), window)
    return out / counts


def curve_stats(values: np.ndarray, window: int = 1, ci: str = "se") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over replicas of the smoothed curves ``[R, E]`` → (mean, low, high) per episode."""
    s = smooth(values, window)
    mean, se = mean_and_se(s, axis=0)
    if ci == "bootstrap" and s.shape[0] > 1:
        from scipy.stats import bootstrap

        res = bootstrap(
            (s,), np.mean, axis=0, confidence_level=CONFIDENCE, n_resamples=999, random_state=0, vectorized=True
        )
        return mean, res.confidence_interval.low, res.confidence_interval.high
    return mean, mean - se, mean + se  # NaN for one replica: no band (matplotlib leaves NaN undrawn)


PANELS = (
    ("a", "total", "cumulative reward (with $R_{rot}$)"),
    ("b", "rotation", "$R_{rot}$"),
    ("c", "total_minus_rotation", "cumulative reward − $R_{rot}$"),
)


def learning_curves(runs: list[Path], path: Path, window: int = 100, ci: str = "se") -> Path:
    """Fig. 4 for the given runs: one row of panels per team size; runs trained without R_rot fill (d)."""
    infos = [(Path(r), run_info(r)) for r in runs]
    sizes = sorted({i["n_agents"] for _, i in infos})
    fig, axes = plt.subplots(len(sizes), 4, figsize=(17, 3.4 * len(sizes)), dpi=110, squeeze=False)
    band = "standard error" if ci == "se" else "95 % bootstrap CI"
    for row, n in enumerate(sizes):
        with_rot = [(r, i) for r, i in infos if i["n_agents"] == n and i["rotation"] > 0]
        without = [(r, i) for r, i in infos if i["n_agents"] == n and i["rotation"] == 0]
        ax = axes[row]
        for r, info in with_rot:
            rec = read_records(r)
            for k, (_, key, _) in enumerate(PANELS):
                m, lo, hi = curve_stats(rec[key], window, ci)
                x = np.arange(1, len(m) + 1)
                ax[k].plot(
                    x,
                    m,
                    lw=1.2,
                    label=f"{info.get('algo', 'iql')}, C_r={info['rotation']:g} ({rec[key].shape[0]} replicas)",
                )
                ax[k].fill_between(x, lo, hi, alpha=0.25)
        for r, info in without:
            rec = read_records(r)
            m, lo, hi = curve_stats(rec["total"], window, ci)
            x = np.arange(1, len(m) + 1)
            ax[3].plot(
                x,
                m,
                lw=1.2,
                color="tab:red",
                label=f"{info.get('algo', 'iql')}, no R_rot ({rec['total'].shape[0]} replicas)",
            )
            ax[3].fill_between(x, lo, hi, alpha=0.25, color="tab:red")
        titles = [f"({t}) {lab}" for t, _, lab in PANELS] + ["(d) cumulative reward, trained without $R_{rot}$"]
        for k in range(4):
            ax[k].set_title(f"n={n}: {titles[k]}", fontsize=9)
            ax[k].set_xlabel("training episode")
            ax[k].grid(alpha=0.3)
            if ax[k].lines:
                ax[k].legend(fontsize=7, loc="lower right")
            else:
                ax[k].text(
                    0.5, 0.5, "no such run given", ha="center", va="center", transform=ax[k].transAxes, color="grey"
                )
        ax[0].set_ylabel("reward per episode")
        lims = [a.get_ylim() for a in (ax[2], ax[3]) if a.lines]
        if lims:
            lo, hi = min(l[0] for l in lims), max(l[1] for l in lims)
            ax[2].set_ylim(lo, hi)
            ax[3].set_ylim(lo, hi)
    fig.suptitle(
        f"Learning curves: mean over replicas, {band} band, moving average over {window} episodes", fontsize=11
    )
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_figheight()))  # room for the title above the top row
    fig.savefig(path)
    plt.close(fig)
    return path
