"""Where a transfer evaluation's networks come from: trained runs (``final_networks.pt``, found through a run
folder, a sweep folder or a sweep's summary.json) and published kept networks (``kept_networks_n<i>.pt``,
written by ``python -m boxpush.evaluation.kept``: the best replicas of one training size, small enough to
commit). Both load into one :class:`Pool` per training team size i; :func:`top_k` picks the replicas a
matrix keeps."""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from ..env import EnvConfig, RewardConfig
from ..env.schema import OBS_LAYOUT_KEYS, recorded_env
from ..env.task import TaskConfig
from ..errors import BoxpushError
from ..learners.qnet import PARAM_NAMES
from ..training.checkpoint import FINAL, CheckpointError, load_final
from .schema import kept_replicas

KEPT_FORMAT = "boxpush.kept_networks/1"
KEPT_NAME = re.compile(r"kept_networks_n(\d+)\.pt")  # one file per training team size


def kept_file_name(n_agents: int) -> str:
    return f"kept_networks_n{n_agents}.pt"


class EvaluationError(BoxpushError, RuntimeError):
    """Bad inputs to the transfer evaluation; the message says what and where."""


def find_network_files(source: Path) -> list[Path]:
    """The network files a source names: a run folder, a sweep folder or a summary.json (their
    ``final_networks.pt``), a folder of published kept networks, or one such file."""
    source = Path(source)
    if source.is_file() and source.suffix == ".json":
        try:
            data = json.loads(source.read_text())
        except (ValueError, RecursionError) as exc:  # RecursionError: nested deeper than json can decode
            raise EvaluationError(f"{source} is not valid JSON ({type(exc).__name__}: {str(exc)[:120]})") from None
        jobs = data.get("jobs") if isinstance(data, dict) else None
        if not isinstance(jobs, list):
            raise EvaluationError(f"{source} is not a sweep summary (no 'jobs' list)")
        for k, j in enumerate(jobs):
            if (
                not isinstance(j, dict)
                or not isinstance(j.get("status", ""), str)
                or not isinstance(j.get("networks") or "", str)
            ):
                raise EvaluationError(
                    f"{source} is not a sweep summary: job {k} is not an object with a string "
                    f"'status' and 'networks' (got {str(j)[:100]})"
                )
        return [Path(j["networks"]) for j in jobs if j.get("status") == "finished" and j.get("networks")]
    if source.is_file() and (source.name == FINAL or KEPT_NAME.fullmatch(source.name)):
        return [source]
    if source.is_dir():
        if (source / FINAL).exists():
            return [source / FINAL]
        found = [
            *source.glob(f"**/{FINAL}"),
            *(f for f in source.glob("**/kept_networks_n*.pt") if KEPT_NAME.fullmatch(f.name)),
        ]
        return sorted(found)
    if source.exists():
        raise EvaluationError(
            f"source {source} is neither a run or sweep folder, a {FINAL}, a kept_networks_n<i>.pt nor a summary.json"
        )
    raise EvaluationError(f"source {source} does not exist")


@dataclass
class Pool:
    """Every replica of every run of one training team size i."""

    n_agents: int
    params: dict  # name -> [R, i, ...]
    scores: torch.Tensor  # [R] final greedy scores from training
    origins: list  # [R] (file, replica index)
    architecture: dict
    layout: dict
    env: dict
    task: dict
    reward: dict
    available: int  # replicas trained: R, or more where a published file holds only the best R of them
    trained_index: torch.Tensor  # [R] each replica's place among those trained (its label in the bootstrap)


def load_pools(sources: list, rotation_weight: float | None = None) -> tuple[dict[int, Pool], list[str]]:
    files = []
    for s in sources:
        found = find_network_files(Path(s))
        if not found:
            raise EvaluationError(f"no trained runs (no {FINAL} or kept_networks_n<i>.pt) under {s}")
        files += found
    files = sorted(set(Path(f).resolve() for f in files))
    loaded = []
    for f in files:
        try:
            data = load_kept(f) if KEPT_NAME.fullmatch(f.name) else load_final(f)
            EnvConfig(**data["env"]), TaskConfig(**data["task"]), RewardConfig(**data["reward"])  # edited by hand?
            (
                [data["obs_layout"][k] for k in OBS_LAYOUT_KEYS],
                [data["architecture"][k] for k in ("obs_size", "hidden", "n_actions")],
            )
        except (FileNotFoundError, CheckpointError) as exc:
            raise EvaluationError(str(exc)) from exc
        except (KeyError, TypeError, ValueError) as exc:
            raise EvaluationError(
                f"{f} is a damaged boxpush final-networks file ({type(exc).__name__}: "
                f"{str(exc).splitlines()[0][:200] if str(exc) else ''})"
            ) from exc
        loaded.append((f, data))
    weights = sorted({float(d["reward"].get("rotation", float("nan"))) for _, d in loaded})
    if rotation_weight is not None:
        loaded = [
            (f, d) for f, d in loaded if float(d["reward"].get("rotation", float("nan"))) == float(rotation_weight)
        ]
        if not loaded:
            raise EvaluationError(f"no runs trained with rotation weight C_r = {rotation_weight}; found {weights}")
    elif len(weights) > 1:
        raise EvaluationError(
            f"the sources mix runs trained with different rotation weights C_r {weights}; "
            "choose one with rotation_weight=<C_r>"
        )
    # one reward design per matrix (a file from before a reward key existed had that key's default)
    designs = {}
    for f, d in loaded:
        designs.setdefault(tuple(sorted(asdict(RewardConfig(**d["reward"])).items())), f)
    if len(designs) > 1:
        first, *others = [dict(k) for k in designs]
        keys = sorted({k for o in others for k in o if o[k] != first[k]})
        raise EvaluationError(
            f"the sources mix runs trained with different rewards (they differ in {', '.join('reward.' + k for k in keys)}: "
            f"{', '.join(str(f) for f in list(designs.values())[:2])}); evaluate each reward design on its own"
        )
    files = [f for f, _ in loaded]
    by_size: dict[int, list] = {}
    layout_ref = env_ref = None
    for f, data in loaded:
        layout = {k: data["obs_layout"][k] for k in OBS_LAYOUT_KEYS}
        if layout_ref is None:
            layout_ref = (f, layout, data["architecture"])
        elif layout != layout_ref[1] or data["architecture"] != layout_ref[2]:
            diff = {k: (layout_ref[1][k], layout[k]) for k in OBS_LAYOUT_KEYS if layout_ref[1][k] != layout[k]}
            raise EvaluationError(
                f"{f} has another observation layout or network than {layout_ref[0]}: "
                f"{diff or 'architecture ' + str((layout_ref[2], data['architecture']))}"
            )
        world = world_of(data["env"], data["task"])
        if env_ref is None:
            env_ref = (f, world)
        elif world != env_ref[1]:
            diff = {k: (env_ref[1].get(k), world.get(k)) for k in world if env_ref[1].get(k) != world.get(k)}
            raise EvaluationError(
                f"{f} was trained in another world than {env_ref[0]}: {diff}; transfer compares team sizes in one world"
            )
        by_size.setdefault(int(data["n_agents"]), []).append((f, data))
    pools = {}
    for i, items in sorted(by_size.items()):
        first = items[0][1]
        published = "replicas_available" in first  # (load_kept's mark)
        if len(items) > 1 and any("replicas_available" in d for _, d in items):
            # the best of each file need not be the best of their union
            raise EvaluationError(
                f"training team size {i} is in {len(items)} sources, one of them published kept networks; "
                "a published file is a size's whole pool: give it alone"
            )
        params = {k: torch.cat([d["params"][k] for _, d in items]) for k in PARAM_NAMES}
        scores = torch.cat([d["final_score"].double() for _, d in items])
        if published:  # the run and replica each was trained as, its place among those trained
            origins = [(run, int(r)) for run, r in first["origins"]]
            available, trained_index = first["replicas_available"], first["trained_index"]
        else:  # each replica's file and index there
            origins = [(str(f), r) for f, d in items for r in range(d["n_seeds"])]
            available, trained_index = len(scores), torch.arange(len(scores))
        pools[i] = Pool(
            i,
            params,
            scores,
            origins,
            first["architecture"],
            layout_ref[1],
            first["env"],
            first["task"],
            first["reward"],
            int(available),
            trained_index,
        )
    return pools, [str(f) for f in files]


def top_k(pool: Pool, k: int | None) -> torch.Tensor:
    """Indices of the k best replicas by final score (default: half of those trained, at least one).

    A published file holds the best replicas already, in rank order, so the replicas kept from it are the
    ones kept from the runs it was written from."""
    R = len(pool.scores)
    k = kept_replicas(pool.available, k)
    if k > R:
        held = f"holds only the {R} best of {pool.available}" if pool.available > R else f"has only {R}"
        raise EvaluationError(f"top_k={k} but training team size {pool.n_agents} {held} replicas")
    # stable ordering: ties keep their load order, so the selection is deterministic
    order = sorted(range(R), key=lambda r: (-float(pool.scores[r]), r))
    return torch.tensor(order[:k])


def world_of(env: dict, task: dict) -> dict:
    """The world a team was trained in: its env config without the team size, and its task (what transfer
    holds fixed)."""
    return {**{k: v for k, v in env.items() if k != "n_agents"}, "task": task}


# what a published file holds besides its params, and of which type
_KEPT_KEYS = {
    "architecture": dict,
    "n_agents": int,
    "obs_layout": dict,
    "env": dict,
    "task": dict,
    "reward": dict,
    "final_score": torch.Tensor,
    "replicas_available": int,
    "origins": list,
    "trained_index": torch.Tensor,
    "params": dict,
}


def load_kept(path: Path) -> dict:
    """A published ``kept_networks_n<i>.pt``, as :func:`load_final` gives a run's networks (float32 params,
    ``n_seeds`` the replicas it holds), with ``replicas_available``: how many its replicas were the best of."""
    path = Path(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(
            f"{path} is unreadable ({type(exc).__name__}: {str(exc).splitlines()[0][:160] if str(exc) else ''})"
        ) from exc
    if not isinstance(data, dict) or data.get("format") != KEPT_FORMAT:
        raise CheckpointError(f"{path} is not a boxpush kept-networks file ({KEPT_FORMAT})")
    bad = [k for k, t in _KEPT_KEYS.items() if not isinstance(data.get(k), t)]
    if not bad and sorted(data["params"]) != sorted(PARAM_NAMES):
        bad = ["params"]
    if bad:
        raise CheckpointError(f"{path} is a damaged boxpush kept-networks file (missing or wrong: {', '.join(bad)})")
    R = len(data["final_score"])
    for k, v in data["params"].items():
        if not isinstance(v, torch.Tensor) or tuple(v.shape[:2]) != (R, data["n_agents"]):
            raise CheckpointError(f"{path} is a damaged boxpush kept-networks file (params.{k})")
    if len(data["origins"]) != R or data["trained_index"].shape != (R,):
        raise CheckpointError(f"{path} is a damaged boxpush kept-networks file (origins or trained_index)")
    return {
        **data,
        "env": recorded_env(data["env"]),
        "obs_layout": recorded_env(data["obs_layout"]),
        "params": {k: v.float() for k, v in data["params"].items()},  # stored in float16 to be small
        "n_seeds": R,
    }
