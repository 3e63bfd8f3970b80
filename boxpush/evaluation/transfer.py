"""The transfer matrix N_i^j (paper "Issues and Experiment Setup", Fig. 5), with random-action noise.

Protocol (the paper's, made precise):

1. Sources (``sources.py``): trained runs (their ``final_networks.pt``) or published kept networks,
   grouped by training team size i. All must share one observation layout (sector count, β, scales), since
   a network only understands its own inputs.
2. For each i, every replica of every run of that size is ranked by its final greedy score (recorded by
   training over ``train.final_eval_episodes`` episodes); the top K are kept (the paper: top 50 of 100;
   default K = half of those trained, at least 1).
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

from pathlib import Path

import numpy as np
import torch

from ..env import BoxPushEnv, EnvConfig, RewardConfig
from ..env.episodes import run_episodes
from ..env.task import TaskConfig, check_in_arena, task_preset
from ..errors import ConfigError
from ..learners.greedy import greedy_actions
from ..learners.qnet import StackedDuelingQNet
from ..stats import cluster_bootstrap_ci, mean_and_se
from ..training.resources import WORLD_BYTES, ResourceError, qnet_params, require_memory
from .merge import add_rows, plan_rows, read_rows
from .schema import TransferConfig
from .sources import EvaluationError, load_pools, top_k, world_of


def transfer_memory(architecture: dict, j: int, worlds: int) -> dict[str, int]:
    """Bytes one cell of test size j allocates: ``worlds`` worlds of j agents and a network per agent per world."""
    obs = int(architecture["obs_size"])
    params = qnet_params(obs, architecture["hidden"])
    return {
        "networks": worlds * j * params * 4 * 2,  # gathered from the pool, then copied into the net
        "worlds": worlds * (WORLD_BYTES + j * obs * 4 * 6),
    }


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
        "replicas_available": {str(i): pools[i].available for i in train_sizes},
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
                    score.numpy(),
                    pools[i].trained_index[replica].numpy(),
                    seed=cell_seed(cfg.seed, BOOTSTRAP, i, j, p),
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
