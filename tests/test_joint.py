"""VDN and QMIX (boxpush/learners/joint.py): their losses against a hand computation, VDN with one agent
against IQL, the independence of replicas, the QMIX mixer against TorchRL's QMixer, and the algo presets."""

import json
import signal
import subprocess
import sys
import time

import helpers
import pytest
import torch
from helpers import filled_learners
from torchrl.modules.models.multiagent import QMixer

from boxpush.env import BoxPushEnv
from boxpush.errors import ConfigError
from boxpush.learners.joint import ReplicaMixers
from boxpush.learners.qnet import PARAM_NAMES
from boxpush.learners.registry import make_learners
from boxpush.learners.schema import IQLConfig, QMIXConfig, VDNConfig

S, N, OBS, GAMMA = 3, 4, 76, 0.99


def filled(cfg, n=N, steps=60, seed=0):
    return filled_learners(cfg, (S, n), OBS, steps, seed)


def chosen_q(learners, params, obs, action):
    """Q_i(s, a_i) ``[B, S, n]`` by the dueling formula, from raw parameters ``[S, n, ...]``."""
    relu = torch.relu
    h = relu(torch.einsum("bsnx,snxh->bsnh", obs, params["w1"]) + params["b1"].squeeze(-2))
    h = relu(torch.einsum("bsnx,snxh->bsnh", h, params["w2"]) + params["b2"].squeeze(-2))
    v = torch.einsum("bsnx,snxh->bsnh", h, params["wv"]) + params["bv"].squeeze(-2)
    a = torch.einsum("bsnx,snxh->bsnh", h, params["wa"]) + params["ba"].squeeze(-2)
    q = v + a - a.mean(-1, keepdim=True)
    return q if action is None else q.gather(-1, action.unsqueeze(-1)).squeeze(-1)


def target_params(learners):
    t = learners.loss.target_local_value_network_params
    return {k: t.get(("module", "0", "module", k)) for k in PARAM_NAMES}


def hand_qmix(mixers_params, E, q, state):
    """QMIX's mixing (Rashid et al. 2018, Eq. in §4) per replica with plain tensor ops: q ``[B, S, n]``."""
    outs = []
    for r in range(q.shape[1]):
        p = {k: v[r] for k, v in mixers_params.items()}
        lin = lambda name, x: x @ p[f"{name}.weight"].T + p[f"{name}.bias"]  # noqa: B023 (used in this iteration)
        s = state[:, r]
        w1 = lin("hyper_w_1", s).abs().view(len(s), -1, E)
        hidden = torch.nn.functional.elu(torch.bmm(q[:, r].unsqueeze(1), w1).squeeze(1) + lin("hyper_b_1", s))
        w2 = lin("hyper_w_final", s).abs()
        v = lin("V.2", torch.relu(lin("V.0", s)))
        outs.append((hidden * w2).sum(-1) + v.squeeze(-1))
    return torch.stack(outs, 1)  # [B, S]


@pytest.mark.parametrize(
    "cfg",
    [VDNConfig(), QMIXConfig(), VDNConfig(update="torchrl"), QMIXConfig(update="torchrl")],
    ids=["vdn", "qmix", "vdn-torchrl", "qmix-torchrl"],
)
def test_team_loss_and_its_gradient_equal_a_hand_computation(cfg):
    learners = filled(cfg)
    td = learners.sample()
    obs, action = td["agents", "observation"], td["agents", "action"]
    nxt = td["next"]
    online = {k: getattr(learners.qnet, k).detach().clone().requires_grad_() for k in PARAM_NAMES}
    target = target_params(learners)
    q = chosen_q(learners, online, obs, action)  # [B, S, n]
    q_next = chosen_q(learners, target, nxt["agents", "observation"], None).amax(-1)  # each agent's max
    if cfg.name == "vdn":
        q_tot, q_tot_next = q.sum(-1), q_next.sum(-1)
    else:
        mixer = learners.mixer
        names = list(mixer.qmixer_params(0))
        per_replica = [mixer.qmixer_params(r) for r in range(S)]
        mix_online = {k: torch.stack([p[k] for p in per_replica]).detach().clone().requires_grad_() for k in names}
        t = learners.loss.target_mixer_network_params
        target_mixer = ReplicaMixers(S, N, OBS, cfg.mixing_embed_dim)
        with torch.no_grad():
            for name, value in target_mixer.named_parameters():
                value.copy_(t.get(("module", name)))
        mix_target = {k: torch.stack([target_mixer.qmixer_params(r)[k] for r in range(S)]) for k in names}
        q_tot = hand_qmix(mix_online, cfg.mixing_embed_dim, q, td["state"])
        q_tot_next = hand_qmix(mix_target, cfg.mixing_embed_dim, q_next, nxt["state"])
    y = nxt["reward"].squeeze(-1) + GAMMA * (~nxt["terminated"].squeeze(-1)).float() * q_tot_next
    per_replica_loss = ((q_tot - y.detach()) ** 2).mean(0)  # [S]
    per_replica_loss.sum().backward()

    loss = learners.update(td)  # one step: the gradient is left in .grad before Adam moves the parameters
    assert loss.shape == (S, N)
    torch.testing.assert_close(loss[:, 0], per_replica_loss.detach(), rtol=1e-5, atol=1e-6)
    assert torch.equal(loss, loss[:, :1].expand(S, N))  # the team's loss, repeated for its agents
    for k in PARAM_NAMES:
        torch.testing.assert_close(getattr(learners.qnet, k).grad, online[k].grad, rtol=1e-4, atol=1e-6)
    if cfg.name == "qmix":
        grads = {name: p.grad for name, p in learners.mixer.named_parameters()}
        probe = ReplicaMixers(S, N, OBS, cfg.mixing_embed_dim)
        with torch.no_grad():
            for name, p in probe.named_parameters():
                p.copy_(grads[name])  # the gradient laid out as parameters, read back under QMixer's names
        for k in names:
            want = mix_online[k].grad
            torch.testing.assert_close(
                torch.stack([probe.qmixer_params(r)[k] for r in range(S)]), want, rtol=1e-4, atol=1e-6
            )


@pytest.mark.parametrize("name", ["vdn", "qmix"])
def test_direct_update_equals_torchrl_qmixerloss_over_consecutive_updates(name):
    """The direct path and TorchRL's QMixerLoss, from the same state and draws: 6 updates, a target copy
    (every 3 steps) and stored steps in between."""
    make = lambda update: (VDNConfig if name == "vdn" else QMIXConfig)(update=update, target_update_steps=3)
    a, b = filled(make("direct")), filled(make("torchrl"))
    env = BoxPushEnv(batch_size=S, n_agents=N, seed=9)
    td = env.reset()
    for step in range(6):
        for learners in (a, b):
            torch.manual_seed(step)
            learners.act(td)
        out, td = env.step_and_maybe_reset(td)
        for learners in (a, b):
            learners.observe(out)
        torch.manual_seed(50 + step)
        la = a.update()
        torch.manual_seed(50 + step)
        lb = b.update()
        torch.testing.assert_close(la, lb, rtol=1e-5, atol=1e-6)
    for (ka, va), (kb, vb) in zip(a.loss.state_dict().items(), b.loss.state_dict().items()):
        assert ka == kb
        torch.testing.assert_close(va, vb, rtol=1e-4, atol=1e-6)


def test_vdn_with_one_agent_is_iql():
    """One agent: Q_tot = Q_1, the same memory, draws and targets; 8 consecutive updates agree."""
    iql, vdn = filled(IQLConfig(update="autograd"), n=1, seed=3), filled(VDNConfig(), n=1, seed=3)
    for k in PARAM_NAMES:
        assert torch.equal(getattr(iql.qnet, k), getattr(vdn.qnet, k)), k
    for step in range(8):
        torch.manual_seed(100 + step)
        a = iql.update()
        torch.manual_seed(100 + step)
        b = vdn.update()
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
    for k in PARAM_NAMES:
        torch.testing.assert_close(getattr(iql.qnet, k), getattr(vdn.qnet, k), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("cfg", [VDNConfig(), QMIXConfig()], ids=["vdn", "qmix"])
def test_a_replica_learns_from_its_own_team_only(cfg):
    """Changing replica 1's minibatch leaves every other replica's gradients unchanged, bit for bit."""
    learners = filled(cfg)
    td = learners.sample()

    def grads(batch):
        learners.loss(batch)["loss"].backward()
        out = {name: p.grad.clone() for name, p in learners.loss.named_parameters() if p.grad is not None}
        learners.optimizer.zero_grad(set_to_none=True)
        return out

    before = grads(td.clone())
    changed = td.clone()
    changed["agents", "observation"][:, 1] += 0.5
    changed["state"][:, 1] += 0.5
    changed["next", "reward"][:, 1] -= 1.0
    after = grads(changed)
    assert before.keys() == after.keys() and before
    for name in before:
        assert not torch.equal(before[name][1], after[name][1]), name
        for r in (0, 2):
            assert torch.equal(before[name][r], after[name][r]), (name, r)


def test_replica_mixers_mix_as_torchrl_qmixer():
    torch.manual_seed(0)
    mixers = ReplicaMixers(S, N, OBS, 8)
    q, state = torch.randn(5, S, N, 1), torch.randn(5, S, OBS)
    out = mixers(q, state)
    assert out.shape == (5, S, 1)
    for r in range(S):
        ref = QMixer(state_shape=(OBS,), mixing_embed_dim=8, n_agents=N, device="cpu")
        ref.load_state_dict(mixers.qmixer_params(r))
        torch.testing.assert_close(out[:, r], ref(q[:, r], state[:, r]), rtol=1e-5, atol=1e-5)
    # monotonic in every agent's value (the mixing weights are non-negative)
    q2 = q.clone()
    q2[..., 2, 0] += 1.0
    assert bool((mixers(q2, state) >= out).all())


@pytest.mark.parametrize("cfg", [VDNConfig(), QMIXConfig()], ids=["vdn", "qmix"])
def test_retiring_replicas_keeps_their_networks_mixers_and_memories(cfg):
    learners = filled(cfg)
    keep = torch.tensor([2, 0])
    sub = learners.subset(keep)
    assert sub.group_shape == (2, N) and type(sub) is type(learners)
    full, part = learners.loss.state_dict(), sub.loss.state_dict()
    for key, value in full.items():
        if value.ndim:
            assert torch.equal(part[key], value[keep]), key
    torch.manual_seed(7)
    assert torch.isfinite(sub.update()).all()


def test_algo_presets_pick_their_learners_and_refuse_a_foreign_name():

    assert type(make_learners(VDNConfig(), (1, 2), OBS)).__name__ == "JointQLearners"
    assert type(make_learners(IQLConfig(), (1, 2), OBS)).__name__ == "IQLearners"
    with pytest.raises(ConfigError, match="algo.name is 'vdn' in this preset"):
        VDNConfig(name="qmix")
    with pytest.raises(ConfigError, match="algo.mixing_embed_dim must be >= 1"):
        QMIXConfig(mixing_embed_dim=0)


# ---------------------------------------------------------------- through train.py
ROOT = helpers.ROOT
TINY = [
    "env.n_agents=2",
    "train.n_seeds=2",
    "train.episodes=30",
    "algo.eps_steps=600",
    "train.eval_every_steps=0",
    "train.final_eval_episodes=2",
    "train.log_every_steps=100",
    "train.progress=false",
    "train.checkpoint_every_steps=100",
]


train = helpers.train


@pytest.mark.parametrize("algo, optimizer", [("vdn", "rmsprop"), ("qmix", "adam")])
def test_killed_joint_run_resumes_bit_identically(algo, optimizer, tmp_path):
    """SIGKILL after the first checkpoint, resume: the same final networks (and, for QMIX, mixers: they
    shape every later update) and episode records as an uninterrupted run; replicas retire on the way (so
    the optimiser's state, RMSprop's too, is cut to the live replicas and restored)."""
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    tiny = [*TINY, f"algo.optimizer={optimizer}"]
    train(f"algo={algo}", *tiny, f"hydra.run.dir={whole}")
    result = json.loads((whole / "result.json").read_text())
    assert result["algo"] == algo and result["env_steps"] > 300
    proc = subprocess.Popen(
        [sys.executable, "train.py", f"algo={algo}", *tiny, f"hydra.run.dir={broken}"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 300
    while not (broken / "checkpoint.pt").exists():
        assert proc.poll() is None and time.time() < deadline, "ended before its first checkpoint"
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (broken / "result.json").exists()
    assert "resumed from" in train(f"algo={algo}", *tiny, f"hydra.run.dir={broken}").stdout
    a = torch.load(whole / "final_networks.pt", weights_only=True)
    b = torch.load(broken / "final_networks.pt", weights_only=True)
    assert a["algo"] == algo
    assert json.loads((broken / "run.json").read_text())["config"]["algo"]["optimizer"] == optimizer
    for k in PARAM_NAMES:
        assert torch.equal(a["params"][k], b["params"][k]), k
    assert (whole / "episodes.csv").read_text() == (broken / "episodes.csv").read_text()
    from boxpush.training.checkpoint import find_checkpoint

    ca, cb = (find_checkpoint(d, warn=print)[0]["learners"]["loss"] for d in (whole, broken))
    assert ca.keys() == cb.keys()
    for k in ca:
        assert torch.equal(ca[k], cb[k]), k


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["vdn", "qmix"])
def test_tiny_joint_training_beats_a_random_team(algo, tmp_path):
    """Eight replicas of a 2-agent team, 200 episodes each (about 75 s on one core).

    At this budget the replicas' final scores range from 0 to about 65, so the bar is on the mean of eight:
    measured (seeds 0 and 1, AMD EPYC Zen 5) VDN 28.9 and 28.7, QMIX 38.7 and 19.9. The bar: twice the random
    team's score and at least 10; the random 2-agent team, over 1,000 episodes from its own generator, scores
    5.9. Three times random (17.8) would lie within the seeds' spread of the mean, so a change of CPU or of
    the physics' last bits could fail it.
    """
    from boxpush.env import EnvConfig
    from boxpush.env.episodes import run_episodes

    run = tmp_path / "run"
    train(
        f"algo={algo}",
        "env.n_agents=2",
        "train.n_seeds=8",
        "train.episodes=200",
        "algo.eps_steps=2000",
        "train.eval_every_steps=0",
        "train.final_eval_episodes=20",
        "train.progress=false",
        "seed=0",
        f"hydra.run.dir={run}",
        timeout=900,
    )
    result = json.loads((run / "result.json").read_text())
    env = BoxPushEnv(EnvConfig(n_agents=2), batch_size=100, seed=5)
    gen = torch.Generator().manual_seed(5)  # its own draws: the global RNG's state depends on the tests before
    random_team = lambda td: torch.randint(0, 6, (100, 2), generator=gen)
    random = run_episodes(env, random_team, episodes_per_world=10)["score"].mean().item()
    print(
        f"{algo}: trained greedy score {result['final_score_mean']:.1f} (replicas {result['final_scores']}) "
        f"vs random team {random:.1f}"
    )
    assert result["final_score_mean"] > max(2 * random, 10)
