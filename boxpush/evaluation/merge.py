"""Rows of earlier transfer evaluations joined to a new one (``evaluate.py add_rows_from=[…]``).

Rows of different training sizes share no random draw and no network (``transfer.cell_seed``), so a row
evaluated before under the same protocol is the row a joint evaluation computes from the same runs:
:func:`plan_rows` checks that before the first cell is played, :func:`add_rows` stacks the rows.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from ..env.schema import recorded_env
from ..training.checkpoint import split_task
from .schema import kept_replicas
from .sources import EvaluationError, world_of


def recorded_world(world: dict) -> dict:
    """A protocol's ``world`` as :func:`world_of` writes it now (one written before the task layer held the
    T's bodies among the env keys, or ``include_beta`` for ``obs_scalars``)."""
    world = recorded_env(world)
    if "task" in world:
        return world
    return world_of(*split_task(world))


# What must agree between an earlier evaluation and this one for its rows to be the rows this one would
# compute: every cell's draws depend on the seed and the cell's (i, j, p) alone (``cell_seed``).
SAME_PROTOCOL = ("test_sizes", "noise", "episodes", "seed", "rotation_weight", "score", "test_task")
ROW_TENSORS = ("mean", "se", "ci95_low", "ci95_high", "success", "replica_mean")  # [noise, i, ...]


def read_rows(path: Path) -> dict:
    """An earlier evaluation's transfer.json, as ``evaluate_rows`` returns it (tensors, NaN for null)."""
    try:
        data = json.loads(path.read_text())
        p = data["protocol"]
        p.setdefault("test_task", "t")  # a file from before the task layer: the T was the only task
        [p[k] for k in (*SAME_PROTOCOL, "train_sizes", "top_k", "replicas_available")]
        out = {
            **data,
            **{k: torch.tensor(np.array(data[k], dtype=np.float64)) for k in ROW_TENSORS},
            "replica_episodes": torch.tensor(data["replica_episodes"], dtype=torch.int64),
        }
    except FileNotFoundError:
        raise EvaluationError(f"add_rows_from: {path} does not exist") from None
    except (ValueError, KeyError, TypeError, RecursionError) as exc:  # RecursionError: nested too deep for json
        raise EvaluationError(
            f"add_rows_from: {path} is not a transfer.json of this version with per-replica "
            f"cell means ({type(exc).__name__}: {str(exc)[:120]})"
        ) from None
    return {**out, "path": str(path)}


def plan_rows(p: dict, top_k_rule: int | None, earlier: list[dict], log=print) -> dict:
    """Which earlier file gives each training size this evaluation (protocol ``p``) does not evaluate itself.

    Rows of different training sizes share no random draw and no network, so a row evaluated before under the
    same protocol is the row this evaluation would compute from the same runs. Refused: another test sizes,
    noise, episodes, seed, C_r or score; another world or observation layout (where the file records them:
    rows of files that do not are listed in ``world_unchecked``); a row whose kept replicas follow another
    top_k rule; a size given by two files. Returns ``{"rows": {i: (file index, row index)}, "origin": {i:
    where the row was evaluated}, "world_unchecked": [sizes]}``.
    """
    origin = {i: "evaluated" for i in p["train_sizes"]}
    rows, unchecked = {}, []
    for n, e in enumerate(earlier):
        q, where = e["protocol"], e["path"]
        for key in SAME_PROTOCOL:
            if q[key] != p[key]:
                raise EvaluationError(
                    f"add_rows_from: {where} has {key} = {q[key]}, this evaluation {p[key]}: "
                    "its rows would not be the ones this protocol computes"
                )
        recorded = all(key in q for key in ("world", "obs_layout"))
        if "world" in q:
            q = {**q, "world": recorded_world(q["world"])}
        if "obs_layout" in q:
            q = {**q, "obs_layout": recorded_env(q["obs_layout"])}
        for key in ("world", "obs_layout"):
            if key not in q:
                log(f"add_rows_from: {where} does not record its {key} (an older file); its rows are taken as given")
            elif q[key] != (ours := json.loads(json.dumps(p[key]))):  # as JSON stores it: tuples are lists there
                diff = {
                    k: (q[key].get(k), ours.get(k))
                    for k in sorted(set(q[key]) | set(ours))
                    if q[key].get(k) != ours.get(k)
                }
                raise EvaluationError(f"add_rows_from: {where} was evaluated on another {key}: {diff}")
        for k, i in enumerate(q["train_sizes"]):
            if origin.get(i) == "evaluated":
                log(f"add_rows_from: training size {i} is evaluated here; the row in {where} is not used")
                continue
            if i in origin:
                raise EvaluationError(f"add_rows_from: training size {i} is in both {origin[i]} and {where}")
            available, kept = q["replicas_available"][str(i)], q["top_k"][str(i)]
            expected = kept_replicas(available, top_k_rule)
            if kept != expected:
                raise EvaluationError(
                    f"add_rows_from: {where} keeps {kept} of {available} replicas of size {i}; "
                    f"this evaluation's top_k={top_k_rule} keeps {expected}"
                )
            earlier_origin = q.get("rows_from", {}).get(str(i), "evaluated")  # a file that merged rows itself
            origin[i] = where if earlier_origin == "evaluated" else earlier_origin
            rows[i] = (n, k)
            if not recorded or i in q.get("world_unchecked", []):
                unchecked.append(i)
    return {"rows": rows, "origin": origin, "world_unchecked": sorted(unchecked)}


def add_rows(result: dict, earlier: list[dict], plan: dict, log=print) -> dict:
    """``result`` with the rows ``plan_rows`` chose from the earlier files: the matrix a joint evaluation of
    all these sizes gives (each row's replica axis cut to its kept replicas, then padded to the widest)."""
    p = result["protocol"]
    rows = {i: (result, k) for k, i in enumerate(p["train_sizes"])}
    rows.update({i: (earlier[n], k) for i, (n, k) in plan["rows"].items()})
    sizes = sorted(rows)
    kept = {i: rows[i][0]["kept_replicas"][str(i)] for i in sizes}
    K = max(len(v) for v in kept.values())

    def stack(key, pad):
        parts = []
        for i in sizes:
            src, k = rows[i]
            t = src[key][:, k] if key in ROW_TENSORS else src[key][k]
            if key in ("replica_mean", "replica_episodes"):
                t = t[..., : len(kept[i])]
                t = torch.cat([t, torch.full((*t.shape[:-1], K - t.shape[-1]), pad, dtype=t.dtype)], -1)
            parts.append(t)
        return torch.stack(parts, 1 if key in ROW_TENSORS else 0)

    merged = {key: stack(key, float("nan")) for key in ROW_TENSORS}
    merged["replica_episodes"] = stack("replica_episodes", 0)
    by = lambda key: {str(i): rows[i][0]["protocol"][key][str(i)] for i in sizes}
    added = [f for i in plan["rows"] for f, _ in kept[i]]  # the files of an added row's kept replicas
    for i in sorted(plan["rows"]):
        log(f"training size {i}: row from {plan['origin'][i]}")
    protocol = {
        **p,
        "train_sizes": sizes,
        "top_k": by("top_k"),
        "replicas_available": by("replicas_available"),
        "rows_from": {str(i): plan["origin"][i] for i in sizes},
    }
    if plan["world_unchecked"]:
        protocol["world_unchecked"] = plan["world_unchecked"]
    return {
        **result,
        **merged,
        "protocol": protocol,
        "sources": sorted(set(result["sources"]) | set(added)),
        "kept_replicas": kept,
    }
