"""The learners: independence of agents and replicas, the update against a plain-torch reference,
the target and ε schedules, and a network moved between team sizes."""

import helpers
import pytest
import torch
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from boxpush.env import BoxPushEnv
from boxpush.learners.greedy import greedy_actions
from boxpush.learners.iql import IQLearners
from boxpush.learners.qnet import PARAM_NAMES, StackedDuelingQNet
from boxpush.learners.schema import UPDATES, IQLConfig
from boxpush.learners.updates import IMPLEMENTATIONS, AutogradUpdate, FusedUpdate

S, N, OBS = 3, 4, 76

# the native update needs a C compiler that builds its kernel (CI's image has gcc); elsewhere its tests skip
from boxpush.learners import native as _native  # noqa: E402

needs_native = pytest.mark.skipif(
    bool(_native.unavailable_reason()), reason=f"native kernel: {_native.unavailable_reason()}"
)
# every kernel build this CPU runs (an AVX-512 CPU runs the avx2 build too): each native case runs once per
# build, the build chosen by the autouse fixture below from the case's `kernel` mark
KERNELS = _native.isas()
NATIVE = [pytest.param("native", marks=[needs_native, pytest.mark.kernel(isa)], id=f"native-{isa}") for isa in KERNELS]


@pytest.fixture(autouse=True)
def _kernel_build(request, monkeypatch):
    mark = request.node.get_closest_marker("kernel")
    if mark is not None:
        monkeypatch.setenv(_native.ISA_ENV, mark.args[0])


def filled_learners(cfg=None, steps=60, seed=0):
    return helpers.filled_learners(cfg or IQLConfig(), (S, N), OBS, steps, seed)


def test_gradient_of_one_agent_touches_only_its_own_parameters():
    learners = filled_learners()
    per_agent = AutogradUpdate(learners).loss(learners.sample())  # [S, n]: the reference's loss
    r, k = 1, 2
    per_agent[r, k].backward()
    for name in PARAM_NAMES:
        g = getattr(learners.qnet, name).grad
        assert g[r, k].abs().sum() > 0, name
        mask = torch.ones(S, N, dtype=torch.bool)
        mask[r, k] = False
        assert g[mask].abs().sum() == 0, name


def test_fused_gradient_of_each_agent_depends_on_its_own_minibatch_only():
    """Changing one agent's minibatch changes that agent's gradient and no other's, bit for bit."""
    learners = filled_learners()
    sample = learners.sample()
    G = S * N
    args = lambda smp: (
        smp["observation"].reshape(G, 32, OBS),
        smp["action"].reshape(G, 32),
        smp["target"].reshape(G, 32),
    )
    fused = FusedUpdate(learners).fused
    fused(*args(sample))
    before = {k: getattr(learners.qnet, k).grad.clone() for k in PARAM_NAMES}
    changed = sample.clone()
    r, k = 2, 1
    changed["observation"][r, k] += 0.5
    changed["target"][r, k] -= 1.0
    fused(*args(changed))
    for name in PARAM_NAMES:
        g = getattr(learners.qnet, name).grad
        assert not torch.equal(g[r, k], before[name][r, k]), name
        mask = torch.ones(S, N, dtype=torch.bool)
        mask[r, k] = False
        assert torch.equal(g[mask], before[name][mask]), name


class PlainDueling(nn.Module):
    """The obvious single-agent dueling DQN, to check the stacked one against."""

    def __init__(self, params: dict):
        super().__init__()
        self.l1, self.l2 = nn.Linear(OBS, 64), nn.Linear(64, 128)
        self.v, self.a = nn.Linear(128, 1), nn.Linear(128, 6)
        with torch.no_grad():
            for layer, tag in ((self.l1, "1"), (self.l2, "2"), (self.v, "v"), (self.a, "a")):
                layer.weight.copy_(params[f"w{tag}"].T)
                layer.bias.copy_(params[f"b{tag}"][0])

    def forward(self, x):
        h = torch.relu(self.l2(torch.relu(self.l1(x))))
        a = self.a(h)
        return self.v(h) + a - a.mean(-1, keepdim=True)


def reference_target(cell, online, target, gamma, double_dqn):
    """The textbook DQN target of one agent's minibatch ``cell`` ``[batch]``."""
    with torch.no_grad():
        nq = target(cell["next", "observation"])
        if double_dqn:
            nv = nq.gather(-1, online(cell["next", "observation"]).argmax(-1, keepdim=True)).squeeze(-1)
        else:
            nv = nq.max(-1).values
        return cell["next", "reward"] + gamma * (1 - cell["next", "terminated"].float()) * nv


@pytest.mark.parametrize("update", [*NATIVE, "fused", "autograd"])
@pytest.mark.parametrize("double_dqn", [False, True])
def test_vectorized_update_equals_per_agent_reference(update, double_dqn):
    learners = filled_learners(IQLConfig(double_dqn=double_dqn, target_update_steps=1000, update=update))
    if update == "native":
        learners.updater.kernel.write_grads = True  # training never reads them; here they are what is checked
    learners.update()  # make online and target networks differ
    net, gamma = learners.qnet, learners.cfg.gamma
    target = {k.split(".")[-1]: v for k, v in learners.loss.target_value_network_params.flatten_keys().items()}
    before = {k: getattr(net, k).detach().clone() for k in PARAM_NAMES}
    adam_before = {k: v for k, v in learners.optimizer.state_dict()["state"].items()}
    sample = learners.sample()
    losses = learners.update(sample)
    for r in range(S):
        for k in range(N):
            online = PlainDueling({p: before[p][r, k] for p in PARAM_NAMES})
            tgt = PlainDueling({p: target[p][r, k] for p in PARAM_NAMES})
            cell = sample[r, k]
            q = online(cell["observation"]).gather(-1, cell["action"][:, None]).squeeze(-1)
            loss = ((q - reference_target(cell, online, tgt, gamma, double_dqn)) ** 2).mean()
            assert losses[r, k].item() == pytest.approx(loss.item(), rel=1e-5, abs=1e-6)
            loss.backward()
            for layer, tag in ((online.l1, "1"), (online.l2, "2"), (online.v, "v"), (online.a, "a")):
                assert torch.allclose(layer.weight.grad.T, getattr(net, f"w{tag}").grad[r, k], rtol=1e-4, atol=1e-6), (
                    tag
                )
                assert torch.allclose(layer.bias.grad, getattr(net, f"b{tag}").grad[r, k, 0], rtol=1e-4, atol=1e-6), tag
    assert adam_before  # Adam had state, i.e. this was a genuine second step


@pytest.mark.parametrize(
    "update,atol", [("fused", 1e-5), *(pytest.param("native", 5e-5, marks=p.marks, id=p.id) for p in NATIVE)]
)
def test_25_consecutive_updates_equal_per_agent_torch_learners(update, atol):
    """The whole learning rule against the obvious implementation: one ``nn.Linear`` dueling net, one target
    copy and one Adam per agent, fed the same minibatches, over 25 updates spanning three target copies
    and terminal transitions: the parameters agree to float32 rounding after every update.

    ``atol``: Adam divides each gradient by the root of its running square, so a gradient of the size of
    float32 rounding (3e-9 beside 0.06 in the same tensor) moves its parameter by up to lr = 1e-3 whatever
    its sign; two orders of float32 additions part there first. The native kernel sums in another order
    than PyTorch's: its gradients agree to 1e-7 (test above), its parameters after 25 steps to 3e-5
    (1/40 of one step), under 5e-5; a wrong term, target or copy moves them by a whole step."""
    cfg = IQLConfig(target_update_steps=10, buffer_size=80, update=update)
    learners = filled_learners(cfg, steps=75)  # the memory wraps around during the updates
    net = learners.qnet
    cells = [(r, k) for r in range(S) for k in range(N)]
    params = lambda r, k: {p: getattr(net, p).detach()[r, k] for p in PARAM_NAMES}
    target = {k.split(".")[-1]: v for k, v in learners.loss.target_value_network_params.flatten_keys().items()}
    online = {c: PlainDueling(params(*c)) for c in cells}
    targets = {c: PlainDueling({p: target[p][c] for p in PARAM_NAMES}) for c in cells}
    adams = {c: torch.optim.Adam(online[c].parameters(), lr=cfg.lr) for c in cells}
    env = BoxPushEnv(batch_size=S, n_agents=N, seed=5)
    td, terminal, copies = env.reset(), 0, 0
    for _ in range(25):
        learners.act(td)
        out, td = env.step_and_maybe_reset(td)
        learners.observe(out)
        if learners.env_steps % cfg.target_update_steps == 0:  # HardUpdate copies in observe, as here
            copies += 1
            for c in cells:
                targets[c].load_state_dict(online[c].state_dict())
        sample = learners.sample()
        terminal += int(sample["next", "terminated"].sum())
        learners.update(sample)
        for c in cells:
            cell = sample[c]
            q = online[c](cell["observation"]).gather(-1, cell["action"][:, None]).squeeze(-1)
            loss = ((q - reference_target(cell, online[c], targets[c], cfg.gamma, False)) ** 2).mean()
            adams[c].zero_grad()
            loss.backward()
            adams[c].step()
            ref = online[c]
            for layer, tag in ((ref.l1, "1"), (ref.l2, "2"), (ref.v, "v"), (ref.a, "a")):
                assert torch.allclose(layer.weight.T, getattr(net, f"w{tag}").detach()[c], rtol=1e-4, atol=atol), (
                    c,
                    tag,
                )
                assert torch.allclose(layer.bias, getattr(net, f"b{tag}").detach()[c][0], rtol=1e-4, atol=atol), (
                    c,
                    tag,
                )
    assert copies >= 2 and terminal > 0


@pytest.mark.parametrize("steps", [40, 130])  # storage partly filled, and wrapped around
def test_stored_targets_equal_targets_computed_from_the_sample(steps):
    learners = filled_learners(IQLConfig(buffer_size=100, target_update_steps=50), steps=steps)
    learners.update()  # online and target differ
    sample = learners.sample()
    G = S * N
    nxt = sample["next"]
    fresh = learners.updater.fused.targets(
        nxt["observation"].reshape(G, 32, OBS), nxt["reward"].reshape(G, 32), nxt["terminated"].reshape(G, 32)
    )
    assert not sample["target"].isnan().any()
    assert torch.allclose(sample["target"].reshape(G, 32), fresh, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("steps", [40, 130])  # storage partly filled, and wrapped around
def test_memory_stores_each_step_once_and_serves_every_agent_its_own_draws(steps):
    learners = filled_learners(IQLConfig(buffer_size=100), steps=steps)
    learners.complete_targets()  # (the native update leaves the newest step's targets to the next update)
    storage = learners.memory.storage
    stored = storage._storage  # [steps, S]: one copy of the shared observation per replica
    assert stored.batch_size == (100, S) and len(storage) == min(steps, 100) and stored["observation"].shape[-1] == OBS
    torch.manual_seed(3)
    index, _ = learners.memory.sampler.sample(storage, 32)
    torch.manual_seed(3)
    draws = torch.randint(len(storage), (32, S, N))  # the draw order of the per-agent memory before
    assert torch.equal(index, draws.permute(1, 2, 0))
    sample = storage.get(index)
    assert sample.batch_size == (S, N, 32)
    for r in range(S):
        for k in range(N):
            t = index[r, k]
            assert torch.equal(sample["observation"][r, k], stored["observation"][t, r])
            assert torch.equal(sample["next", "observation"][r, k], stored["next", "observation"][t, r])
            assert torch.equal(sample["action"][r, k], stored["action"][t, r, k])
            assert torch.equal(sample["next", "terminated"][r, k], stored["next", "terminated"][t, r])
            assert torch.equal(sample["target"][r, k], stored["target"][t, r, k])
    assert storage.get(slice(0, 5)).batch_size == (5, S)  # any other index goes to the base class


def test_the_memory_writes_what_torchrls_own_storage_writes(monkeypatch):
    """SharedObservationStorage.set writes an env step leaf by leaf; TorchRL's LazyTensorStorage.set, given
    the same steps through the same replay buffer, must end with the same tensors, length and cursor."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from boxpush.learners.replay import SharedObservationStorage, transition

    class TorchRLWrites(SharedObservationStorage):
        set = LazyTensorStorage.set

    base_writes = []
    torchrl_set = LazyTensorStorage.set
    monkeypatch.setattr(
        LazyTensorStorage, "set", lambda self, *a, **k: base_writes.append(1) or torchrl_set(self, *a, **k)
    )

    memories = [
        TensorDictReplayBuffer(storage=kind(50), batch_size=8) for kind in (SharedObservationStorage, TorchRLWrites)
    ]
    env = BoxPushEnv(batch_size=S, n_agents=N, seed=4)
    td = env.reset()
    torch.manual_seed(4)
    for _ in range(70):  # past the end: the round-robin cursor wraps around
        td["agents", "action"] = torch.randint(0, 6, (S, N))
        out, td = env.step_and_maybe_reset(td)
        for memory in memories:
            memory.extend(transition(out))
    fast, reference = (m.storage for m in memories)
    assert len(fast) == len(reference) == 50 and fast._last_cursor == reference._last_cursor
    # (target is NaN until the learners compute it, in both)
    torch.testing.assert_close(fast._storage.to_dict(), reference._storage.to_dict(), rtol=0, atol=0, equal_nan=True)
    assert len(base_writes) == 1  # the fast memory's first write (which allocates the storage) went to TorchRL


def test_target_network_is_copied_exactly_every_200_env_steps():
    learners = filled_learners(steps=0)
    env = BoxPushEnv(batch_size=S, n_agents=N, seed=1)
    td = env.reset()
    copies, previous = [], None
    for t in range(1, 651):
        learners.act(td)
        out, td = env.step_and_maybe_reset(td)
        online = learners.qnet.w1.detach().clone()
        learners.observe(out)  # the copy happens here, before this step's update
        if learners.ready():
            learners.update()
        w = learners.loss.target_value_network_params.flatten_keys()["module.0.module.w1"].clone()
        if previous is not None and not torch.equal(w, previous):
            copies.append(t)
        previous = w
        if t in (200, 400, 600):  # a copy of the online network as it was when the step was stored
            assert torch.equal(w, online)
    assert copies == [200, 400, 600]


def test_epsilon_reaches_its_floor_at_step_250000_and_stays():
    learners = IQLearners(IQLConfig(), (1, 1), OBS)
    env = BoxPushEnv(n_agents=1)
    td = env.reset()
    learners.act(td)
    step, _ = env.step_and_maybe_reset(td)
    seen = {}
    for t in range(1, 251_001):
        if t in (1, 125_000, 249_999, 250_000, 251_000):
            learners.observe(step)
            seen[t] = learners.epsilon
        else:  # ε depends on the step count only; skip the storage work of the steps in between
            learners.env_steps += 1
    assert seen[1] == pytest.approx(1.0 - 0.99 / 250_000, abs=1e-7)
    assert seen[125_000] == pytest.approx(1.0 - 0.99 / 2, abs=1e-6)
    assert seen[249_999] > 0.01
    assert seen[250_000] == pytest.approx(0.01, abs=1e-7) and seen[251_000] == pytest.approx(0.01, abs=1e-7)
    assert learners.explore.eps.item() == pytest.approx(0.01)  # the module that acts sees it


def test_exploration_coin_is_per_agent():
    learners = IQLearners(IQLConfig(eps_init=0.5, eps_end=0.5), (S, N), OBS)
    env = BoxPushEnv(batch_size=S, n_agents=N)
    td = env.reset()
    greedy = learners.greedy(td.clone())["agents", "action"]
    torch.manual_seed(0)
    changed = torch.stack([(learners.act(td.clone())["agents", "action"] != greedy) for _ in range(400)]).float()
    # random with probability 0.5, and a random action equals the greedy one 1/6 of the time: 5/12 per agent
    assert torch.allclose(changed.mean(0), torch.full((S, N), 5 / 12), atol=0.09)
    # and each agent tosses its own coin: two agents of one world change together with probability
    # (5/12)² = 0.17 (one coin for the whole world would make it 0.5 · (5/6)² = 0.35)
    both = (changed[:, :, :, None] * changed[:, :, None, :]).mean(0)  # [S, N, N]
    pairs = both[:, ~torch.eye(N, dtype=torch.bool)]
    assert pairs.mean().item() == pytest.approx((5 / 12) ** 2, abs=0.05)


def test_network_moved_to_another_team_gives_the_same_q_values():
    torch.manual_seed(0)
    net = StackedDuelingQNet((2, 5), OBS)  # 2 replicas of a 5-agent team
    obs = torch.randn(7, OBS)
    # a 3-agent team of replica 1: agents 4, 0, 4 (repeats allowed, as when j > i)
    idx = (torch.tensor([[1, 1, 1]]), torch.tensor([[4, 0, 4]]))
    team = StackedDuelingQNet.from_params(net.params(), net.architecture(), idx)
    assert team.group_shape == (1, 3)
    for name, p in team.params().items():  # the moved networks' parameters are exact copies
        assert torch.equal(p[0], net.params()[name][1][[4, 0, 4]]), name
    q_team = team(obs[:, None, None].expand(7, 1, 3, OBS))
    q_all = net(obs[:, None, None].expand(7, 2, 5, OBS))
    # the same parameters, but a batched product of 3 networks and one of 10 may be blocked differently by
    # the matrix library (seen on AVX2-only CPUs), so the Q-values agree to float32 rounding, not bit for bit
    torch.testing.assert_close(q_team[:, 0], q_all[:, 1][:, [4, 0, 4]], rtol=1e-5, atol=1e-6)


def test_a_network_rebuilt_from_its_params_is_a_copy_and_draws_no_random_numbers():
    torch.manual_seed(0)
    net = StackedDuelingQNet((2, 3), OBS)
    rng = torch.get_rng_state()
    copy = StackedDuelingQNet.from_params(net.params(), net.architecture())
    assert torch.equal(torch.get_rng_state(), rng)
    obs = torch.randn(5, 2, 3, OBS)
    assert torch.equal(copy(obs), net(obs))
    with torch.no_grad():
        copy.w1.zero_()
    assert net.w1.abs().sum() > 0  # its own parameters, not views of the saved ones
    with pytest.raises(ValueError, match="w1 has shape"):
        StackedDuelingQNet.from_params(net.params(), {**net.architecture(), "obs_size": OBS - 1})


def test_acting_without_exploration_takes_the_evaluation_greedy_actions():
    # training acts through TorchRL's QValueModule and EGreedyModule; evaluation, transfer and figures
    # through greedy_actions: with exploration switched off (ε = 1 otherwise) they must choose alike
    torch.manual_seed(0)
    learners = IQLearners(IQLConfig(), (S, N), OBS)
    td = BoxPushEnv(batch_size=S, n_agents=N).reset()
    td.set(("agents", "observation"), torch.randn(S, N, OBS))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        acted = learners.act(td.clone())["agents", "action"]
    assert torch.equal(acted, greedy_actions(learners.qnet, td["agents", "observation"]))


def test_greedy_actions_serve_each_world_with_its_replica():
    torch.manual_seed(0)
    net = StackedDuelingQNet((2, 3), OBS)
    obs = torch.randn(4, 3, OBS)  # worlds 0, 2 → replica 0; worlds 1, 3 → replica 1
    act = greedy_actions(net, obs)
    for b in range(4):
        q = net(obs[b][None, None].expand(1, 2, 3, OBS))[0, b % 2]
        assert torch.equal(act[b], q.argmax(-1))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"batch_size": 2000}, "batch_size"),
        ({"eps_init": 1.5}, "eps_init"),
        ({"eps_end": -0.1}, "eps_end"),
        ({"gamma": 1.2}, "gamma"),
        ({"lr": 0}, "lr"),
        ({"learning_starts": 8}, "learning_starts"),
        ({"hidden": [64]}, "hidden"),
    ],
)
def test_bad_algo_settings_fail_with_the_key_named(kwargs, match):
    from boxpush.env import ConfigError

    with pytest.raises(ConfigError, match=match):
        IQLConfig(**kwargs)


@pytest.mark.parametrize("eps", [0.0, 0.3, 1.0])
def test_act_takes_the_torchrl_policys_actions_from_the_same_draws(eps):
    """``act`` skips the policy's tensordict chain; a seed must still give the same actions and leave the
    random stream where the policy leaves it."""
    learners = IQLearners(IQLConfig(eps_init=eps, eps_end=eps), (S, N), OBS)
    td = BoxPushEnv(batch_size=S, n_agents=N).reset()
    for trial in range(5):
        td.set(("agents", "observation"), torch.randn(S, N, OBS))
        torch.manual_seed(trial)
        expected = learners.policy(td.clone())["agents", "action"]
        after_policy = torch.rand(())
        torch.manual_seed(trial)
        acted = learners.act(td.clone())["agents", "action"]
        assert acted.dtype == expected.dtype == torch.int64
        assert torch.equal(acted, expected)
        assert torch.equal(torch.rand(()), after_policy)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(
            learners.act(td.clone())["agents", "action"], learners.policy(td.clone())["agents", "action"]
        )


def test_fused_adam_step_is_adams_step_bit_for_bit():
    from boxpush.learners.optim import fused_adam_step

    torch.manual_seed(0)
    make = lambda: [nn.Parameter(torch.randn(3, 5, 7)), nn.Parameter(torch.randn(3, 1, 7))]
    a, b = make(), make()
    for p, q in zip(a, b):
        q.data.copy_(p.data)
    opt_a = torch.optim.Adam(a, lr=1e-3, fused=True)
    opt_b = torch.optim.Adam(b, lr=1e-3, fused=True)
    for step in range(25):
        grads = [torch.randn_like(p) * 10 ** (step % 5 - 2) for p in a]
        for p, q, g in zip(a, b, grads):
            p.grad, q.grad = g.clone(), g.clone()
        opt_a.step()
        if step == 1:  # from the second call on, the state exists and Adam.step must not be needed
            opt_b.step = lambda *args, **kwargs: pytest.fail("fused_adam_step fell back to Adam.step")
        fused_adam_step(opt_b)  # the first call, with no state yet, goes through Adam.step itself
        for p, q in zip(a, b):
            assert torch.equal(p, q)
    for p, q in zip(a, b):
        for key in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(opt_a.state[p][key], opt_b.state[q][key]), key
    assert opt_b.state_dict()["state"][0]["step"].item() == 25


@pytest.mark.parametrize(
    "kernel", [pytest.param(isa, marks=[needs_native, pytest.mark.kernel(isa)]) for isa in KERNELS]
)
def test_native_training_steps_follow_the_fused_ones(kernel):
    """The native loop as training runs it (acting through the compiled forward, the newest step's targets
    computed inside the update, minibatches read from the memory in place) against the fused loop from the
    same seed, over 30 steps with target copies: the same actions and losses up to float32 rounding, and
    every stored target as the fused update would store it."""
    runs = {}
    for update in ("fused", "native"):
        learners = filled_learners(IQLConfig(update=update, target_update_steps=9, buffer_size=50), steps=35)
        env = BoxPushEnv(batch_size=S, n_agents=N, seed=7)
        td, actions, losses, pending = env.reset(), [], [], 0
        torch.manual_seed(11)
        for _ in range(30):
            learners.act(td)
            actions.append(td["agents", "action"].clone())
            out, td = env.step_and_maybe_reset(td)
            learners.observe(out)
            pending += getattr(learners.updater, "pending", None) is not None
            losses.append(learners.update())
        runs[update] = learners, torch.stack(actions), torch.stack(losses), pending
    (fused, fused_actions, fused_losses, _), (native, native_actions, native_losses, pending) = (
        runs["fused"],
        runs["native"],
    )
    assert pending >= 25  # the newest step's targets were left to the update on every step but the copies
    assert torch.equal(native_actions, fused_actions)
    assert torch.allclose(native_losses, fused_losses, rtol=1e-3, atol=1e-6)
    stored = native.memory.storage._storage
    nxt = stored["next"]
    recomputed = native.updater.fused.stored_targets(nxt["observation"], nxt["reward"], nxt["terminated"])
    assert not stored["target"].isnan().any()
    assert torch.allclose(stored["target"], recomputed, rtol=1e-5, atol=1e-6)
    assert torch.allclose(stored["target"], fused.memory.storage._storage["target"], rtol=1e-4, atol=1e-5)


@needs_native
def test_without_a_compiler_auto_falls_back_to_fused_and_native_is_refused(monkeypatch, tmp_path):
    from boxpush.env import ConfigError
    from boxpush.learners import auto_update, native

    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("BOXPUSH_CACHE", str(tmp_path))
    native._build.cache_clear()
    try:
        assert "does not run" in native.unavailable_reason()
        kind, why = auto_update.resolve(IQLConfig(update="auto"), 8, OBS)
        assert kind == "fused" and "not available" in why
        assert IQLearners(IQLConfig(), (2, 2), OBS).update_kind == "fused"
        with pytest.raises(ConfigError, match="algo.update=native is not available here: the C compiler"):
            IQLConfig(update="native")
    finally:
        monkeypatch.undo()
        native._build.cache_clear()
    # layer widths the kernel cannot serve: the same, whatever the compiler
    assert auto_update.resolve(IQLConfig(hidden=[64, 100]), 8, OBS)[0] == "fused"
    with pytest.raises(ConfigError, match="multiples of 16"):
        IQLConfig(hidden=[64, 100], update="native")


@needs_native
def test_auto_keeps_the_faster_update_times_once_per_shape_and_leaves_the_rng_alone(monkeypatch, tmp_path):
    from boxpush.learners import auto_update, native

    monkeypatch.setenv("BOXPUSH_CACHE", str(tmp_path))
    native._build.cache_clear()
    calls = []
    real = auto_update.time_updates
    try:
        for native_s, fused_s, expected in ((0.001, 0.002, "native"), (0.002, 0.001, "fused")):
            monkeypatch.setattr(auto_update, "time_updates", lambda *a, t=(native_s, fused_s): calls.append(a) or t)
            G = 4 if expected == "native" else 6  # two shapes: each is timed once
            for _ in range(2):
                kind, why = auto_update.resolve(IQLConfig(), G, OBS)
                assert kind == expected, why
            assert "cached" in why and "native (" in why and "fused" in why
        assert len(calls) == 2  # once per shape; the second choice of each came from the cache
        assert auto_update.resolve(IQLConfig(update="fused"), 4, OBS) == ("fused", "set by algo.update")
        # the real timing, at a tiny shape: a number for each, and the global RNG untouched
        state = torch.get_rng_state()
        native_s, fused_s = real(2, OBS, [64, 128], 6, 32)
        assert native_s > 0 and fused_s > 0
        assert torch.equal(torch.get_rng_state(), state)
    finally:
        monkeypatch.undo()
        native._build.cache_clear()


def test_a_damaged_kernel_in_the_cache_is_built_again(monkeypatch, tmp_path):
    from boxpush.learners import native

    if native.unavailable_reason():
        pytest.skip(f"native kernel: {native.unavailable_reason()}")
    monkeypatch.setenv("BOXPUSH_CACHE", str(tmp_path))
    try:
        for damage in (lambda b: b[: len(b) // 2], lambda b: b""):  # truncated, emptied
            native._build.cache_clear()
            lib = native._load()[0].path
            damaged = lib.with_name("damaged")  # a new file in its place (this process has the old one mapped)
            damaged.write_bytes(damage(lib.read_bytes()))
            damaged.replace(lib)
            native._build.cache_clear()
            dll, reason = native._load()
            assert reason == "" and dll.vector_width in (8, 16)
            assert native._intact(dll.path)
    finally:
        monkeypatch.undo()
        native._build.cache_clear()


@pytest.mark.skipif(len(KERNELS) < 2 or bool(_native.unavailable_reason()), reason="one kernel build runs on this CPU")
def test_the_avx2_and_avx512_builds_compute_the_same_q_values():
    """Each product sums over its inner index in the same order whatever the vector width and register
    tiling, so the forward is meant to be the same float32 computation in both builds (only Adam's
    estimates differ). Held to float32 rounding rather than bit for bit: the two builds are compiled
    separately, and this equality has only been argued from the code, not yet seen on an AVX-512 CPU."""
    torch.manual_seed(0)
    net = StackedDuelingQNet((3, 5), OBS)
    obs = torch.randn(40, OBS)
    rows = torch.randint(0, 40, (15, 9))
    q = [_native.dueling_q(net.params(), net.architecture(), obs, rows, isa=isa) for isa in KERNELS]
    for other in q[1:]:
        torch.testing.assert_close(other, q[0], rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("update", [*NATIVE, "fused"])
def test_a_nan_in_the_memory_reaches_the_loss(update):
    """The trainer stops a run on a non-finite loss: a NaN input must reach it (a ReLU that maps NaN to 0
    would hide it in a dead unit while it spreads through Adam)."""
    learners = filled_learners(IQLConfig(update=update), steps=40)
    learners.complete_targets()
    learners.memory.storage._storage["observation"][:, 1] = float("nan")  # every stored step of replica 1
    loss = learners.update()
    assert not loss[1].isfinite().any() and loss[[0, 2]].isfinite().all()


def test_each_algo_update_is_one_implementation_of_the_update_interface():
    """``auto`` resolves to one of them; the learners hold the one named and call nothing else."""
    assert set(IMPLEMENTATIONS) == set(UPDATES) - {"auto"}
    kinds = [k for k in IMPLEMENTATIONS if k != "native" or not _native.unavailable_reason()]
    for kind in kinds:
        learners = IQLearners(IQLConfig(update=kind), (1, 2), OBS)
        assert learners.update_kind == kind and isinstance(learners.updater, IMPLEMENTATIONS[kind])
    assert IQLearners(IQLConfig(update="auto"), (1, 2), OBS).update_kind in ("native", "fused")
