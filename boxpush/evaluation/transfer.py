"""The transfer matrix N_i^j (paper "Issues and Experiment Setup", Fig. 5), with random-action noise.

Protocol (the paper's, made precise):

1. Sources: trained runs (their ``final_networks.pt``), grouped by training team size i. All must share one
   observation layout (sector count, β, scales), since a network only understands its own inputs.
2. For each i, every replica of every run of that size is ranked by its final greedy score (recorded by
   training over ``train.final_eval_episodes`` episodes); the top K are kept (the paper: top 50 of 100;
   default K = half of those present, at least 1).
3. Cell (i, j) runs M test episodes (the paper: 100). Each episode draws one replica uniformly from the top
   K; if j <= i it deploys j of the replica's i networks drawn without replacement, if j > i all i networks
   plus j − i more drawn with replacement from the same replica.
4. Noise p: at every step each agent's action is replaced by a uniformly random one with probability p
   (p = 0.1 is the paper's "10 % random agent actions").
5. The score of an episode is its goal reward (Eq. 9): 100·|sin α|·|cos β| on reaching the target, 0
   otherwise. A cell reports the mean score over its M episodes, the standard error of that mean (the
   spread over test episodes only), and a 95 % interval from a bootstrap over the kept replicas, each with
   the episodes it played (``stats.cluster_bootstrap_ci``): the replicas are the unit that was trained, so the
   interval is what says whether two cells differ. NaN when only one replica is kept.

Every random choice (replicas, networks, noise, start jitter) comes from ``seed`` and the cell's own
(i, j, p), never from which other sizes, noise levels or runs are evaluated with it: a cell's numbers
depend only on the runs of size i and the seed (``cell_seed``). The teams and starts of (i, j) are the
same at every noise level, so the noise comparison is paired. The M episodes of one cell run as one
batched env (M worlds) and their networks as one stacked forward: no loop over episodes or agents.
A cell gets an env of its own because a world's float rounding depends on its place in the shared
pymunk space (``PhysicsWorlds``), so worlds shared with other cells would tie their results to them.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from ..env import BoxPushEnv, EnvConfig, RewardConfig
from ..env.episodes import run_episodes
from ..env.schema import OBS_LAYOUT_KEYS
from ..env.task import TaskConfig, check_in_arena, task_preset
from ..errors import BoxpushError, ConfigError
from ..learners.greedy import greedy_actions
from ..learners.qnet import PARAM_NAMES, StackedDuelingQNet
from ..stats import cluster_bootstrap_ci, mean_and_se
from ..training.checkpoint import FINAL, CheckpointError, load_final, split_task
from ..training.resources import WORLD_BYTES, ResourceError, qnet_params, require_memory
from .schema import TransferConfig


class EvaluationError(BoxpushError, RuntimeError):
    """Bad inputs to the transfer evaluation; the message says what and where."""


def find_network_files(source: Path) -> list[Path]:
    """The ``final_networks.pt`` files a source names: a run folder, a sweep folder, or a summary.json."""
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
    if source.is_file() and source.name == FINAL:
        return [source]
    if source.is_dir():
        if (source / FINAL).exists():
            return [source / FINAL]
        return sorted(source.glob(f"**/{FINAL}"))
    if source.exists():
        raise EvaluationError(f"source {source} is neither a run or sweep folder, a {FINAL} nor a summary.json")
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


def load_pools(sources: list, rotation_weight: float | None = None) -> tuple[dict[int, Pool], list[str]]:
    files = []
    for s in sources:
        found = find_network_files(Path(s))
        if not found:
            raise EvaluationError(f"no trained runs (no {FINAL}) under {s}")
        files += found
    files = sorted(set(Path(f).resolve() for f in files))
    loaded = []
    for f in files:
        try:
            data = load_final(f)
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
        params = {k: torch.cat([d["params"][k] for _, d in items]) for k in PARAM_NAMES}
        scores = torch.cat([d["final_score"].double() for _, d in items])
        origins = [(str(f), r) for f, d in items for r in range(d["n_seeds"])]
        pools[i] = Pool(
            i,
            params,
            scores,
            origins,
            items[0][1]["architecture"],
            layout_ref[1],
            items[0][1]["env"],
            items[0][1]["task"],
            items[0][1]["reward"],
        )
    return pools, [str(f) for f in files]


def transfer_memory(architecture: dict, j: int, worlds: int) -> dict[str, int]:
    """Bytes one cell of test size j allocates: ``worlds`` worlds of j agents and a network per agent per world."""
    obs = int(architecture["obs_size"])
    params = qnet_params(obs, architecture["hidden"])
    return {
        "networks": worlds * j * params * 4 * 2,  # gathered from the pool, then copied into the net
        "worlds": worlds * (WORLD_BYTES + j * obs * 4 * 6),
    }


def top_k(pool: Pool, k: int | None) -> torch.Tensor:
    """Indices of the k best replicas by final score (default: half of them, at least one)."""
    R = len(pool.scores)
    k = max(1, R // 2) if k is None else k
    if k > R:
        raise EvaluationError(f"top_k={k} but training team size {pool.n_agents} has only {R} replicas")
    # stable ordering: ties keep their load order, so the selection is deterministic
    order = sorted(range(R), key=lambda r: (-float(pool.scores[r]), r))
    return torch.tensor(order[:k])


def sample_teams(
    kept: torch.Tensor, i: int, j: int, episodes: int, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """For each episode a replica from ``kept`` and j agent indices into its i networks.

    j <= i: j distinct networks; j > i: all i networks (in random order) then j − i drawn with replacement.
    Returns ``replica [M]`` and ``agents [M, j]``.
    """
    replica = kept[torch.randint(len(kept), (episodes,), generator=gen)]
    perm = torch.argsort(torch.rand(episodes, i, generator=gen), dim=1)  # a random permutation per episode
    if j <= i:
        agents = perm[:, :j]
    else:
        extra = torch.randint(i, (episodes, j - i), generator=gen)
        agents = torch.cat([perm, extra], dim=1)
    return replica, agents


TEAMS, STARTS, NOISE, BOOTSTRAP = 0, 1, 2, 3  # the random streams of a cell (``cell_seed``)


def cell_seed(seed: int, stream: int, i: int, j: int, p: float = 0.0) -> int:
    """A 64-bit seed for one random stream of cell (i, j, p), from the base seed and these alone.

    numpy's ``SeedSequence`` hashes the base seed with the spawn key, so streams of different cells or
    kinds are independent, and one cell's seed does not change when other cells are added or removed.
    p enters by its float64 bits (exact; 0.1 and 0.1000001 are different cells).
    """
    key = (stream, int(i), int(j), int(np.float64(p).view(np.uint64)))
    return int(np.random.SeedSequence(int(seed), spawn_key=key).generate_state(1, np.uint64)[0])


def world_of(env: dict, task: dict) -> dict:
    """The world a team was trained in: its env config without the team size, and its task (what transfer
    holds fixed)."""
    return {**{k: v for k, v in env.items() if k != "n_agents"}, "task": task}


def recorded_world(world: dict) -> dict:
    """A protocol's ``world`` as :func:`world_of` writes it now (one written before the task layer held the
    T's bodies among the env keys)."""
    if "task" in world:
        return world
    return world_of(*split_task(world))


def evaluate_transfer(cfg: TransferConfig, log=print) -> dict:
    """The matrix of ``cfg``'s sources, with the rows of ``cfg.add_rows_from`` it does not evaluate itself."""
    earlier = [read_rows(Path(f)) for f in cfg.add_rows_from]  # a missing or foreign file fails at once
    plan = {}

    def check(protocol):  # after the runs are loaded, before the first cell: a mismatch costs no evaluation
        plan.update(plan_rows(protocol, cfg.top_k, earlier, log))

    result = evaluate_rows(cfg, log, before_cells=check if earlier else None)
    return add_rows(result, earlier, plan, log) if earlier else result


def evaluate_rows(cfg: TransferConfig, log=print, before_cells=None) -> dict:
    """The matrix of ``cfg``'s sources alone; ``before_cells(protocol)`` is called once the protocol is known."""
    pools, files = load_pools(cfg.sources, cfg.rotation_weight)
    train_sizes = sorted(int(i) for i in cfg.train_sizes) if cfg.train_sizes is not None else sorted(pools)
    missing = [i for i in train_sizes if i not in pools]
    if missing:
        raise EvaluationError(f"no trained runs for team size(s) {missing}; found sizes {sorted(pools)}")
    test_sizes = sorted(int(j) for j in cfg.test_sizes)
    noise = [float(p) for p in cfg.noise]
    kept = {i: top_k(pools[i], cfg.top_k) for i in train_sizes}
    ref = pools[train_sizes[0]]
    arch = ref.architecture
    test_task = TaskConfig(**ref.task) if cfg.test_task is None else task_preset(cfg.test_task)
    try:
        check_in_arena(test_task, float(ref.env["arena_size"]))
    except ConfigError as exc:
        raise EvaluationError(f"test_task {test_task.name}: {exc}") from None
    M, I, P = cfg.episodes, len(train_sizes), len(noise)
    try:  # before any env or network is built: a cell of the largest test size is what must fit
        require_memory(
            transfer_memory(arch, max(test_sizes), M),
            f"test team size {max(test_sizes)}",
            "test smaller team sizes or fewer episodes",
        )
    except ResourceError as exc:
        raise EvaluationError(str(exc)) from None
    mean = torch.zeros(P, I, len(test_sizes), dtype=torch.float64)
    se = torch.zeros_like(mean)
    success = torch.zeros_like(mean)
    ci = torch.zeros(2, P, I, len(test_sizes), dtype=torch.float64)  # [low/high, noise, i, j]
    protocol = {
        "train_sizes": train_sizes,
        "test_sizes": test_sizes,
        "noise": noise,
        "episodes": M,
        "top_k": {str(i): len(kept[i]) for i in train_sizes},
        "replicas_available": {str(i): len(pools[i].scores) for i in train_sizes},
        "seed": cfg.seed,
        "rotation_weight": float(next(iter(pools.values())).reward.get("rotation", float("nan"))),
        "world": world_of(ref.env, ref.task),  # what the teams were trained in
        "test_task": test_task.name,
        "obs_layout": ref.layout,
        "score": "goal reward (Eq. 9), 0 when the target is not reached",
    }
    if before_cells is not None:
        before_cells(protocol)
    # per kept replica (in ``kept_replicas`` order) its mean score and episode count in each cell, for
    # replica-level inference over groups of cells (rows of different i share no replica); NaN: not kept / drawn
    K = max(len(k) for k in kept.values())
    replica_mean = torch.full((P, I, len(test_sizes), K), float("nan"), dtype=torch.float64)
    replica_episodes = torch.zeros(I, len(test_sizes), K, dtype=torch.int64)  # the same at every noise level
    for jj, j in enumerate(test_sizes):
        for ii, i in enumerate(train_sizes):
            teams = torch.Generator().manual_seed(cell_seed(cfg.seed, TEAMS, i, j))
            replica, agents = sample_teams(kept[i], i, j, M, teams)
            net = StackedDuelingQNet.from_params(pools[i].params, arch, (replica[:, None], agents))  # group [M, j]
            policy = lambda td, net=net: greedy_actions(net, td["agents", "observation"])  # episode m: team m

            for pp, p in enumerate(noise):
                # a fresh env per noise level too: a cell's result then cannot depend on what ran before it
                env = BoxPushEnv(
                    EnvConfig(**{**ref.env, "n_agents": j}),
                    RewardConfig(),
                    batch_size=M,
                    seed=cell_seed(cfg.seed, STARTS, i, j),
                    task=test_task,
                )
                flips = torch.Generator().manual_seed(cell_seed(cfg.seed, NOISE, i, j, p))
                res = run_episodes(env, policy, episodes_per_world=1, noise=p, generator=flips)
                order = torch.argsort(res["world"])  # back into world order
                score = res["score"].double()[order]
                mean[pp, ii, jj], se[pp, ii, jj] = mean_and_se(score)
                low, high = cluster_bootstrap_ci(
                    score.numpy(), replica.numpy(), seed=cell_seed(cfg.seed, BOOTSTRAP, i, j, p)
                )
                ci[:, pp, ii, jj] = torch.tensor([max(low, 0.0), min(high, 100.0)])  # a score lies in 0-100
                slot = (replica[:, None] == kept[i][None, :]).double().argmax(1)  # episode -> place in kept list
                count = torch.bincount(slot, minlength=len(kept[i]))
                total = torch.zeros(len(kept[i]), dtype=torch.float64).index_add_(0, slot, score)
                replica_mean[pp, ii, jj, : len(kept[i])] = torch.where(
                    count > 0, total / count.clamp(min=1), float("nan")
                )
                replica_episodes[ii, jj, : len(kept[i])] = count
                success[pp, ii, jj] = res["success"].double()[order].mean()
        log(f"test team size j={j}: {P * I * M} episodes done")
    return {
        "protocol": protocol,
        "sources": files,
        "kept_replicas": {str(i): [pools[i].origins[r] for r in kept[i].tolist()] for i in train_sizes},
        "mean": mean,
        "se": se,
        "ci95_low": ci[0],
        "ci95_high": ci[1],
        "success": success,
        "replica_mean": replica_mean,
        "replica_episodes": replica_episodes,
    }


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
            expected = max(1, available // 2) if top_k_rule is None else top_k_rule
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
