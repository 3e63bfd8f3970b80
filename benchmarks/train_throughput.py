"""Training throughput of the vectorized learners beside the obvious per-agent loop and TorchRL's own
multi-agent network, in the same run.

For each (n agents, S replicas), one thread:

* native:    the real training step (``IQLearners`` + ``BoxPushEnv``, ``algo.update=native``, what the default
             ``auto`` picks where a C compiler builds its kernel): act, env step, store (with the step's TD
             targets), one update of all S × n agents, network by network in compiled C (``native.py``).
* fused:     the same step with ``algo.update=fused`` (``auto``'s fallback): the update in PyTorch operators
             over all networks at once (``dqn_update.py``).
* autograd:  the same step with ``algo.update=autograd``: TorchRL's ``DQNLoss`` and autograd on the same
             stacked networks and memory (the reference the other updates are tested against).
* naive:     the obvious implementation: one ``nn.Module`` dueling DQN, one Adam and one target network
             per agent, a Python loop over the S × n agents for acting and for the update; the same env.
* peer:      the bare update (online and target forward, squared TD error, backward, fused Adam; no env or
             replay) of TorchRL's ``MultiAgentMLP`` (vmap over the S × n agents, ``share_params=False``) with
             the same layers (76-64-128-7, the 7 outputs combined as V + A − mean(A)).
* bare:      the bare native and fused updates (forward, backward, Adam on a fixed minibatch with stored
             targets; no env, no replay, no TorchRL): what each loop would reach if acting, stepping the
             worlds and storing cost nothing.

With ``--device cuda`` (a GPU, ``train.device``) it prints instead, per config, the fused loop and the
bare fused update on that device beside the CPU's native and fused ones (the worlds stay on the CPU).

It prints agent-updates/s (counted over all replicas), replica-steps/s, the speed-ups over the naive loop,
and the share of this machine's float32 matmul peak (a 2048² matmul, measured here with the same thread
count) that a column reaches, counting 2.68 MFLOP per agent-update (forward + backward of (76, 64, 128, 6)
at batch 32; the target network's forward is not counted): at the peak, one core would do about
peak / 2.68 MFLOP agent-updates per second.

Each column is timed in ``--repeats`` rounds interleaved with the other columns, and its best round is
reported: this VM's speed drifts by 10-30 % within seconds, and the best round is the least disturbed.

Usage: ``python benchmarks/train_throughput.py [--configs 8x16 8x32] [--seconds 3] [--repeats 3] [--threads 1]
[--device cuda]``
"""

from __future__ import annotations

import argparse
import copy
import time

import torch
from torch import nn

from boxpush.env import BoxPushEnv, EnvConfig
from boxpush.env.geometry import N_ACTIONS
from boxpush.learners.iql import IQLearners
from boxpush.learners.native import machine_summary
from boxpush.learners.optim import fused_adam_step
from boxpush.learners.schema import IQLConfig

OBS, ACTIONS = EnvConfig().obs_size, N_ACTIONS  # the paper's 76 inputs, 6 push regions


def agent_update_flop(batch: int = 32, hidden=(64, 128)) -> float:
    macs = OBS * hidden[0] + hidden[0] * hidden[1] + hidden[1] * (1 + ACTIONS)
    return 3 * 2 * macs * batch  # forward, then backward ≈ twice the forward


def matmul_peak(seconds: float) -> float:
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    a @ b
    count, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a @ b
        count += 1
    return count * 2 * 2048**3 / (time.perf_counter() - t0)


class Dueling(nn.Module):
    def __init__(self):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(OBS, 64), nn.ReLU(), nn.Linear(64, 128), nn.ReLU())
        self.v, self.a = nn.Linear(128, 1), nn.Linear(128, ACTIONS)

    def forward(self, x):
        h = self.trunk(x)
        a = self.a(h)
        return self.v(h) + a - a.mean(-1, keepdim=True)


class NaiveLearners:
    """One module, optimizer, target and replay memory per agent; loops over agents."""

    def __init__(self, S: int, n: int, cfg: IQLConfig):
        self.S, self.n, self.cfg = S, n, cfg
        self.nets = [Dueling() for _ in range(S * n)]
        self.targets = [copy.deepcopy(m) for m in self.nets]
        self.opts = [torch.optim.Adam(m.parameters(), lr=cfg.lr) for m in self.nets]
        N = cfg.buffer_size
        self.obs = torch.zeros(S * n, N, OBS)
        self.next_obs = torch.zeros(S * n, N, OBS)
        self.act = torch.zeros(S * n, N, dtype=torch.long)
        self.rew = torch.zeros(S * n, N)
        self.term = torch.zeros(S * n, N)
        self.size = self.cursor = self.steps = 0

    def actions(self, obs):  # obs [S, n, OBS]
        out = torch.empty(self.S, self.n, dtype=torch.long)
        with torch.no_grad():
            for g, net in enumerate(self.nets):
                r, k = divmod(g, self.n)
                out[r, k] = net(obs[r, k]).argmax() if torch.rand(()) > 0.1 else torch.randint(0, ACTIONS, ())
        return out

    def store(self, out):
        c = self.cursor
        a = out["agents"]
        self.obs[:, c] = a["observation"].reshape(-1, OBS)
        self.act[:, c] = a["action"].reshape(-1)
        nxt = out["next", "agents"]
        self.next_obs[:, c] = nxt["observation"].reshape(-1, OBS)
        self.rew[:, c] = nxt["reward"].reshape(-1)
        self.term[:, c] = nxt["terminated"].reshape(-1).float()
        self.cursor = (c + 1) % self.cfg.buffer_size
        self.size = min(self.size + 1, self.cfg.buffer_size)
        self.steps += 1

    def update(self):
        for g, (net, tgt, opt) in enumerate(zip(self.nets, self.targets, self.opts)):
            i = torch.randint(self.size, (self.cfg.batch_size,))
            q = net(self.obs[g, i]).gather(-1, self.act[g, i, None]).squeeze(-1)
            with torch.no_grad():
                y = self.rew[g, i] + self.cfg.gamma * (1 - self.term[g, i]) * tgt(self.next_obs[g, i]).max(-1).values
            loss = ((q - y) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            if self.steps % self.cfg.target_update_steps == 0:
                tgt.load_state_dict(net.state_dict())


def calls_per_second(fn, seconds: float, device: str = "cpu") -> float:
    """Rate of ``fn`` over at least ``seconds`` (and 3 calls); on a GPU, until its queued work is done."""
    sync = (lambda: torch.cuda.synchronize(device)) if torch.device(device).type == "cuda" else lambda: None
    sync()
    count, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or count < 3:
        fn()
        count += 1
    sync()
    return count / (time.perf_counter() - t0)


def bare(S: int, n: int, update: str, device: str = "cpu"):
    """The ``update`` alone (forward, backward, Adam step as training runs it) on a fixed minibatch."""
    cfg = IQLConfig(update=update)
    learners = IQLearners(cfg, (S, n), OBS, device=device)
    G, B = S * n, cfg.batch_size
    x, action, y = torch.randn(G, B, OBS), torch.randint(0, ACTIONS, (G, B)), torch.randn(G, B)
    x, action, y = x.to(device), action.to(device), y.to(device)
    rows = torch.arange(G * B).view(G, B)

    def one_update():
        if update == "native":
            learners.updater.kernel(x, rows, action, y)
        else:
            learners.updater.fused(x, action, y=y)
            fused_adam_step(learners.optimizer)

    return one_update


def peer(S: int, n: int):
    """The bare update of TorchRL's ``MultiAgentMLP`` with the same layers."""
    from torchrl.modules import MultiAgentMLP

    cfg, G = IQLConfig(), S * n
    make = lambda: MultiAgentMLP(
        n_agent_inputs=OBS,
        n_agent_outputs=1 + ACTIONS,
        n_agents=G,
        centralized=False,
        share_params=False,
        depth=2,
        num_cells=cfg.hidden,
        activation_class=nn.ReLU,
    )
    net, target = make(), make()
    target.load_state_dict(net.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, fused=True)
    B = cfg.batch_size
    obs, next_obs = torch.randn(B, G, OBS), torch.randn(B, G, OBS)
    action, reward = torch.randint(0, ACTIONS, (B, G, 1)), torch.randn(B, G)

    def q(module, x):
        va = module(x)
        a = va[..., 1:]
        return va[..., :1] + a - a.mean(-1, keepdim=True)

    def one_update():
        with torch.no_grad():
            y = reward + cfg.gamma * q(target, next_obs).max(-1).values
        loss = ((q(net, obs).gather(-1, action).squeeze(-1) - y) ** 2).mean(0).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return one_update


def training_step(S: int, n: int, kind: str, device: str = "cpu"):
    """One full training step (act, env, store, update) of the ``kind`` loop, its memory already filled
    past ``learning_starts``."""
    cfg = IQLConfig(update="fused" if kind == "naive" else kind)
    env = BoxPushEnv(batch_size=S, n_agents=n, seed=0)
    td = env.reset()
    if kind == "naive":
        learners = NaiveLearners(S, n, cfg)

        def one_step():
            nonlocal td
            td.set(("agents", "action"), learners.actions(td["agents", "observation"]))
            out, td = env.step_and_maybe_reset(td)
            learners.store(out)
            if learners.size >= cfg.learning_starts:
                learners.update()
    else:
        learners = IQLearners(cfg, (S, n), OBS, device=device)

        def one_step():
            nonlocal td
            learners.act(td)
            out, td = env.step_and_maybe_reset(td)
            learners.observe(out)
            if learners.ready():
                learners.update()

    for _ in range(cfg.learning_starts + 3):
        one_step()
    return one_step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", nargs="+", default=["8x8", "8x16", "8x32", "1x100"], help="n_agents x n_seeds")
    ap.add_argument("--seconds", type=float, default=3.0, help="timed seconds per column, over all rounds")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds per column; the best counts")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", help="time the fused loop and update on this device (cuda) beside the CPU's instead")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # as training does (train.flush_denormal): subnormal Adam moments cost up to 4x
    torch.manual_seed(0)
    if args.device:
        print(machine_summary())
        return device_table(args)
    peak = matmul_peak(2.0)
    flop = agent_update_flop()
    print(machine_summary())
    print(
        f"torch threads={args.threads}; float32 matmul peak {peak / 1e9:.1f} GFLOP/s; {flop / 1e6:.2f} MFLOP per agent-update "
        f"(at the peak: {peak / flop:,.0f} agent-updates/s)"
    )
    print("agent-updates/s (replica-steps/s); × naive: speed-up over the naive loop; % peak: share of the matmul peak")
    print(
        "| n | S | native loop | fused loop | autograd loop | naive loop | native × naive | fused × naive | autograd × naive "
        "| native % peak | peer: MultiAgentMLP bare update | bare native update | bare fused update | bare native % peak |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for spec in args.configs:
        n, S = (int(x) for x in spec.split("x"))
        steps = {kind: training_step(S, n, kind) for kind in ("native", "fused", "autograd", "naive")}
        steps["peer"], steps["bare native"], steps["bare fused"] = peer(S, n), bare(S, n, "native"), bare(S, n, "fused")
        for fn in steps.values():
            fn()  # the first call allocates (workspaces, optimizer state)
        # the VM's speed drifts within seconds: every column is timed in each of --repeats interleaved
        # rounds, and its best round counts (the least disturbed one)
        rate = {kind: 0.0 for kind in steps}
        for _ in range(args.repeats):
            for kind, fn in steps.items():
                rate[kind] = max(rate[kind], calls_per_second(fn, args.seconds / args.repeats))
        updates = {k: v * S * n for k, v in rate.items()}
        cell = lambda k: f"{updates[k]:,.0f} ({rate[k] * S:,.0f})"
        pct = lambda k: f"{updates[k] * flop / peak:.0%}"
        x_naive = lambda k: f"{rate[k] / rate['naive']:.1f}x"
        print(
            f"| {n} | {S} | {cell('native')} | {cell('fused')} | {cell('autograd')} | {cell('naive')} | "
            f"{x_naive('native')} | {x_naive('fused')} | {x_naive('autograd')} | {pct('native')} | "
            f"{updates['peer']:,.0f} | {updates['bare native']:,.0f} | {updates['bare fused']:,.0f} | {pct('bare native')} |",
            flush=True,
        )


def device_table(args) -> None:
    """The fused loop and bare update on ``args.device`` beside the CPU's native and fused ones."""
    from boxpush.learners.registry import DeviceError, learner_device

    try:
        device = str(learner_device(args.device))
    except DeviceError as exc:
        raise SystemExit(f"train_throughput.py: {exc}") from None
    name = torch.cuda.get_device_name(device) if device.startswith("cuda") else device
    print(f"device: {name}; the worlds step on the CPU. agent-updates/s (replica-steps/s)")
    print(
        f"| n | S | CPU native loop | CPU fused loop | {device} fused loop | {device} × best CPU loop "
        f"| CPU bare native update | CPU bare fused update | {device} bare fused update |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for spec in args.configs:
        n, S = (int(x) for x in spec.split("x"))
        steps = {
            "native": (training_step(S, n, "native"), "cpu"),
            "fused": (training_step(S, n, "fused"), "cpu"),
            "device": (training_step(S, n, "fused", device), device),
            "bare native": (bare(S, n, "native"), "cpu"),
            "bare fused": (bare(S, n, "fused"), "cpu"),
            "bare device": (bare(S, n, "fused", device), device),
        }
        for fn, _ in steps.values():
            fn()
        rate = {kind: 0.0 for kind in steps}
        for _ in range(args.repeats):  # interleaved rounds, the best counts (as in the CPU table)
            for kind, (fn, on) in steps.items():
                rate[kind] = max(rate[kind], calls_per_second(fn, args.seconds / args.repeats, on))
        cell = lambda k: f"{rate[k] * S * n:,.0f} ({rate[k] * S:,.0f})"
        bare_cell = lambda k: f"{rate[k] * S * n:,.0f}"
        print(
            f"| {n} | {S} | {cell('native')} | {cell('fused')} | {cell('device')} | "
            f"{rate['device'] / max(rate['native'], rate['fused']):.2f}x | {bare_cell('bare native')} | "
            f"{bare_cell('bare fused')} | {bare_cell('bare device')} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
