"""Memory estimates made before anything large is allocated, so that a run too big for this machine stops at
once with a number instead of building worlds for minutes and then being killed by the kernel."""

from __future__ import annotations

from pathlib import Path

from ..env.geometry import N_ACTIONS
from ..errors import BoxpushError

WORLD_BYTES = 32 * 1024  # one BoxPushEnv world with its cached state (measured: 28 kB)


class ResourceError(BoxpushError, RuntimeError):
    pass


def gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def _read(path: str) -> str | None:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return None


def available_memory() -> int | None:
    """Bytes this process can still allocate: the smaller of the kernel's MemAvailable and what the cgroup
    limit leaves (a Slurm job or container is held to its limit, not to the machine's memory)."""
    values = []
    meminfo = _read("/proc/meminfo")
    if meminfo:
        for line in meminfo.splitlines():
            if line.startswith("MemAvailable:"):
                values.append(int(line.split()[1]) * 1024)
    for limit_file, usage_file in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ):
        limit, usage = _read(limit_file), _read(usage_file)
        if limit and usage and limit.isdigit() and usage.isdigit() and int(limit) < 1 << 60:
            values.append(int(limit) - int(usage))
    return min(values) if values else None


def qnet_params(obs_size: int, hidden) -> int:
    """Parameters of one agent's dueling network (obs, h1, h2, value 1 + advantage N_ACTIONS)."""
    h1, h2 = (int(h) for h in hidden)
    return obs_size * h1 + h1 + h1 * h2 + h2 + h2 * N_ACTIONS + N_ACTIONS + h2 + 1


def training_memory(cfg) -> dict[str, int]:
    """Bytes a training run allocates, by part (``cfg``: a RunConfig)."""
    S, n, obs = cfg.train.n_seeds, cfg.env.n_agents, cfg.env.obs_size
    agents = S * n
    # per stored step of a replica (the learners store it once per replica): observation and next observation
    # (float32), done and terminated; per agent its action (int64), reward and TD target (float32). Measured:
    # 638 bytes at 76 inputs and 2 agents before the reward was stored per agent (+4 per agent since); this
    # bound says 668
    replay = cfg.algo.buffer_size * S * (2 * obs * 4 + 12 + 24 * n)
    # online, target, gradient, Adam's two moments, the frozen final snapshot; plus a minibatch (observation
    # and next observation) and its activations (online forward and backward, target forward)
    nets = agents * qnet_params(obs, cfg.algo.hidden) * 4 * 6
    nets += agents * cfg.algo.batch_size * (2 * obs + 3 * sum(int(h) for h in cfg.algo.hidden)) * 4
    test_worlds = S * max(cfg.train.eval_episodes, cfg.train.final_eval_episodes)
    held_back = S * n if cfg.reward.credit == "difference" else 0  # the counterfactual worlds (env/credit.py)
    worlds = (S + held_back + test_worlds) * WORLD_BYTES + test_worlds * n * obs * 4 * 4
    # allocator slack, episode buffers of the evaluations, TensorBoard: measured at S = 24, n = 4, the peak
    # resident growth of a run was 1.29x the three parts above
    working = (replay + nets + worlds) * 3 // 10
    return {"replay memories": replay, "networks": nets, "worlds": worlds, "working memory": working}


def require_memory(parts: dict[str, int], what: str, advice: str, available: int | None = None) -> None:
    """Raise ResourceError when the estimate exceeds the memory available now."""
    available = available_memory() if available is None else available
    total = sum(parts.values())
    if available is not None and total > available:
        detail = ", ".join(f"{k} {gb(v)}" for k, v in parts.items())
        raise ResourceError(
            f"{what} needs about {gb(total)} of memory ({detail}) but only {gb(available)} is available; {advice}"
        )
