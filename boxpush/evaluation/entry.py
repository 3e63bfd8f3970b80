"""What ``evaluate.py`` does once Hydra has composed the config: run the protocol, write the outputs.

Outputs go to a hidden ``.partial`` folder first and are moved into the output folder only when all of them
are written, so an interrupted or failed evaluation never leaves files that look like a result.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from ..errors import BoxpushError, ConfigError
from ..training.entry import remove_unused_run_folder


def fail(message: str, code: int = 2):
    print(f"boxpush: error: {message}", file=sys.stderr)
    sys.exit(code)


def write_outputs(result: dict, out: Path) -> list[Path]:
    from ..analysis.transfer_plots import fig5, heatmap

    p = result["protocol"]
    cells = ("mean", "se", "ci95_low", "ci95_high", "success")
    mean, se, low, high, success = (result[k].numpy() for k in cells)
    partial = out / ".partial"
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    with open(partial / "transfer.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "noise",
                "train_size",
                "test_size",
                "mean_score",
                "se_score",
                "ci95_low",
                "ci95_high",
                "success_rate",
                "episodes",
            ]
        )
        for a, noise in enumerate(p["noise"]):
            for r, i in enumerate(p["train_sizes"]):
                for c, j in enumerate(p["test_sizes"]):
                    w.writerow(
                        [
                            noise,
                            i,
                            j,
                            *(
                                "" if np.isnan(x[a, r, c]) else f"{x[a, r, c]:.4f}"  # NaN: one replica or episode
                                for x in (mean, se, low, high, success)
                            ),
                            p["episodes"],
                        ]
                    )
    nulls = lambda t: np.where(np.isnan(t.numpy()), None, t.numpy()).tolist()  # JSON has no NaN
    payload = {
        **{k: v for k, v in result.items() if k not in (*cells, "replica_mean", "replica_episodes")},
        **{k: nulls(result[k]) for k in (*cells, "replica_mean")},
        "replica_episodes": result["replica_episodes"].tolist(),
        "axes": "mean, se, ci95_*, success: [noise][train_size][test_size]; replica_mean: [noise][train_size][test_size][kept replica]; replica_episodes: [train_size][test_size][kept replica]",
    }
    (partial / "transfer.json").write_text(json.dumps(payload, indent=2))
    span = lambda d: (
        f"{min(d.values())}" if min(d.values()) == max(d.values()) else f"{min(d.values())}–{max(d.values())}"
    )
    counts = (
        f"{p['episodes']} episodes per cell, top {span(p['top_k'])} of {span(p['replicas_available'])} replicas per i"
    )
    for a, noise in enumerate(p["noise"]):
        heatmap(
            mean[a],
            low[a],
            high[a],
            p["train_sizes"],
            p["test_sizes"],
            noise,
            counts,
            partial / f"heatmap_noise{noise:g}.png",
        )
    fig5(mean, low, high, p["train_sizes"], p["test_sizes"], p["noise"], counts, partial / "fig5.png")
    written = []
    for f in sorted(partial.iterdir()):
        target = out / f.name
        f.replace(target)
        written.append(target)
    partial.rmdir()
    return written


def evaluate_from_hydra(cfg: DictConfig) -> dict:
    from hydra.core.hydra_config import HydraConfig

    try:
        tcfg = OmegaConf.to_object(cfg)
    except ConfigError as exc:
        fail(f"bad configuration: {exc}")
    except OmegaConfBaseException as exc:  # omegaconf's own checks (types, missing values); a bug is no config error
        fail(f"bad configuration: {str(exc).splitlines()[0]}")
    # torch and the env only once the configuration is accepted, as in train.py
    from .transfer import evaluate_transfer

    out = Path(tcfg.output_dir) if tcfg.output_dir else Path(HydraConfig.get().runtime.output_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        fail(f"cannot write to output folder {out}: {exc.strerror or exc}")
    t0 = time.perf_counter()
    try:
        result = evaluate_transfer(tcfg)
    except BoxpushError as exc:  # a refused source or protocol, a machine without the memory
        if not tcfg.output_dir:  # Hydra's own output folder of a refused evaluation: nothing in it is a result
            remove_unused_run_folder(out)
        fail(str(exc))
    except KeyboardInterrupt:
        fail("interrupted (SIGINT); no result files were written", 130)
    written = write_outputs(result, out)
    print(
        f"boxpush: transfer matrix ({len(result['protocol']['train_sizes'])} x {len(result['protocol']['test_sizes'])}, "
        f"noise {result['protocol']['noise']}) in {time.perf_counter() - t0:.0f} s; wrote:"
    )
    for w in written:
        print(f"  {w}")
    return {"output_dir": str(out)}
