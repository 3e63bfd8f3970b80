"""Learners of a joint team value, VDN and QMIX, beside the paper's independent learners (``iql.py``).

Both keep one dueling DQN per agent (the same stacked networks, acting and ε-greedy exploration as IQL:
execution stays decentralised) but learn them through a team value ``Q_tot`` of the agents' chosen-action
values, trained on the team reward (every agent already receives the same reward):

* VDN (Sunehag et al. 2018): ``Q_tot = Σ_i Q_i(s, a_i)``, TorchRL's ``VDNMixer``;
* QMIX (Rashid et al. 2018): ``Q_tot = f_s(Q_1, …, Q_n)``, a mixing network whose non-negative weights come
  from hypernetworks of the state, TorchRL's ``QMixer``; the state is the shared observation.

The loss is TorchRL's ``QMixerLoss``: the squared TD(0) error of ``Q_tot`` against
``r + γ (1 − terminated) f_target(max_a Q_target_i(s', a))``, with a hard target copy (``HardUpdate``) of
both the agents' networks and the mixer. The minibatch is one draw of whole team transitions per replica
(:class:`JointSampler`), the same 32 time steps for all agents of a replica. Adam, the replay memory,
ε and the target cadence are IQL's.

Replicas: the S replicas of a run stay independent. VDN has no parameters and sums over the agent dim only.
QMIX needs one mixer per replica, which TorchRL's ``QMixer`` (one module, every leading dim a batch dim)
does not provide: :class:`ReplicaMixers` stacks the parameters of S ``QMixer`` s and computes ``QMixer``'s
mixing for all of them at once.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules.models.multiagent import QMixer, VDNMixer
from torchrl.objectives import QMixerLoss, ValueEstimators

from .iql import IQLearners
from .qnet import PARAM_NAMES, dueling_forward, flat, q_from_heads
from .replay import JointSampler
from .updates import DQNUpdate


class ReplicaMixers(nn.Module):
    """S independent QMIX mixers, one per replica, as one module with stacked parameters.

    ``forward(chosen [*B, S, n, 1], state [*B, S, state]) -> [*B, S, 1]``: replica r's values are mixed by
    mixer r only, with the arithmetic of TorchRL's ``QMixer.mix`` (tests/test_joint.py checks each replica
    against a ``QMixer`` holding its parameters). The parameters are those of S ``QMixer`` s, initialised as
    ``QMixer`` initialises itself. Why not ``QMixer`` itself: it is one mixer for every leading dim, and
    calling it per replica through ``torch.vmap`` + ``functional_call`` cost about 5x VDN's whole update;
    here the four state layers (two hypernetworks, the hidden bias, V's first layer) are one batched product.
    """

    LAYERS = ("hyper_w_1", "hyper_b_1", "hyper_w_final", "V.0")  # the linear layers that read the state

    def __init__(self, n_replicas: int, n_agents: int, state_size: int, embed_dim: int):
        super().__init__()
        self.n_agents, self.embed_dim = int(n_agents), int(embed_dim)
        mixers = [
            QMixer(state_shape=(state_size,), mixing_embed_dim=embed_dim, n_agents=n_agents, device="cpu")
            for _ in range(n_replicas)
        ]
        params, _ = torch.func.stack_module_state(mixers)  # {"hyper_w_1.weight": [S, out, in], ...}
        # the state layers side by side, stored [S, in, out] for the product: [S, state, E·n + 3E]
        self.w_state = nn.Parameter(
            torch.cat([params[f"{k}.weight"].transpose(1, 2) for k in self.LAYERS], -1).contiguous()
        )
        self.b_state = nn.Parameter(torch.cat([params[f"{k}.bias"] for k in self.LAYERS], -1).unsqueeze(1).contiguous())
        self.w_v = nn.Parameter(params["V.2.weight"].transpose(1, 2).contiguous())  # [S, E, 1]
        self.b_v = nn.Parameter(params["V.2.bias"].unsqueeze(1).contiguous())  # [S, 1, 1]

    def qmixer_params(self, replica: int) -> dict[str, torch.Tensor]:
        """Replica ``replica``'s parameters under ``QMixer``'s names (to load into a ``QMixer``)."""
        E, n = self.embed_dim, self.n_agents
        widths = {"hyper_w_1": E * n, "hyper_b_1": E, "hyper_w_final": E, "V.0": E}
        w, b = (
            self.w_state[replica].split(list(widths.values()), -1),
            self.b_state[replica, 0].split(list(widths.values()), -1),
        )
        out = {}
        for (k, _), wk, bk in zip(widths.items(), w, b):
            out[f"{k}.weight"], out[f"{k}.bias"] = wk.T, bk
        out["V.2.weight"], out["V.2.bias"] = self.w_v[replica].T, self.b_v[replica, 0]
        return out

    def forward(self, chosen: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        S, n, E = self.w_state.shape[0], self.n_agents, self.embed_dim
        lead = chosen.shape[:-3]
        q = chosen.reshape(-1, S, n).transpose(0, 1)  # [S, B, n]
        s = state.reshape(-1, S, state.shape[-1]).transpose(0, 1)  # [S, B, state]
        h = torch.baddbmm(self.b_state, s, self.w_state)  # [S, B, E·n + 3E]
        w1, b1, w_final, v1 = h.split([E * n, E, E, E], -1)
        w1 = w1.abs().unflatten(-1, (n, E))  # [S, B, n, E]: non-negative, so Q_tot is monotonic in each Q_i
        hidden = nn.functional.elu((q.unsqueeze(-2) @ w1).squeeze(-2) + b1)  # [S, B, E]
        v = torch.baddbmm(self.b_v, torch.relu(v1), self.w_v)  # [S, B, 1]: V(s) in place of a last bias
        y = (hidden * w_final.abs()).sum(-1, keepdim=True) + v
        return y.transpose(0, 1).reshape(*lead, S, 1)


class JointQLearners(IQLearners):
    """VDN or QMIX learners of all agents of all replicas, ``group_shape = (S, n)``: acting, memory, ε,
    target copies and checkpoints as :class:`IQLearners`; the update through a team value."""

    def _build_optimizer(self) -> torch.optim.Optimizer:
        """``algo.optimizer``: Adam (as IQL) or RMSprop, the optimiser of QMIX's paper (Rashid et al. 2018), with
        torch's defaults (α = 0.99, ε = 1e-8; PyMARL uses ε = 1e-5)."""
        if self.cfg.optimizer == "rmsprop":
            return torch.optim.RMSprop(self.loss.parameters(), lr=self.cfg.lr)
        return super()._build_optimizer()

    def _build_loss(self) -> QMixerLoss:
        cfg = self.cfg
        S, n = self.group_shape
        agents = ("agents", "chosen_action_value")
        if cfg.name == "vdn":
            mixer = TensorDictModule(
                VDNMixer(n_agents=n, device=self.device), in_keys=[agents], out_keys=["chosen_action_value"]
            )
        else:
            mixer = TensorDictModule(
                # initialised on the CPU, as the agents' networks: moved before the loss copies its targets
                ReplicaMixers(S, n, self.qnet.obs_size, cfg.mixing_embed_dim).to(self.device),
                in_keys=[agents, "state"],
                out_keys=["chosen_action_value"],
            )
        # self.greedy is the agents' networks with their greedy action: the loss's local value network
        loss = QMixerLoss(self.greedy, mixer, loss_function="l2", delay_value=True, action_space="categorical")
        loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
        return loss

    def _build_update(self) -> TeamUpdate:
        return TeamUpdate(self)

    def _sampler(self) -> JointSampler:
        return JointSampler(self.group_shape[0])

    def target_params(self) -> dict[str, torch.Tensor]:
        target = self.loss.target_local_value_network_params  # HardUpdate copies into these in place
        return {k: target.get(("module", "0", "module", k)) for k in PARAM_NAMES}

    @property
    def mixer(self) -> nn.Module:
        return self.loss.mixer_network.module

    def sample(self, keys=None) -> TensorDictBase:
        """A minibatch of team transitions in ``QMixerLoss``'s layout ``[batch, S]``: ``("agents", …)``
        ``[batch, S, n, …]``, ``state`` and team reward and flags ``[batch, S, …]``."""
        storage = self.memory.storage
        index, _ = self.memory.sampler.sample(storage, self.cfg.batch_size)
        steps = storage.gather_steps(
            index,
            (
                "observation",
                "action",
                ("next", "observation"),
                ("next", "reward"),
                ("next", "done"),
                ("next", "terminated"),
            ),
        )
        return self.loss_input(steps)

    def loss_input(self, steps: TensorDictBase) -> TensorDict:
        """Stored steps ``[S, batch]`` (``replay.transition``'s layout) as ``QMixerLoss`` reads them."""
        S, B = steps.batch_size
        n = self.group_shape[1]
        obs = steps.get("observation").transpose(0, 1)  # [batch, S, obs]
        nxt = steps.get("next")
        next_obs = nxt.get("observation").transpose(0, 1)
        flag = lambda key: nxt.get(key).transpose(0, 1).unsqueeze(-1)  # [batch, S, 1]
        per_agent = lambda x: x.unsqueeze(-2).expand(B, S, n, x.shape[-1])  # one shared observation per agent
        return TensorDict(
            {
                "agents": TensorDict(
                    {"observation": per_agent(obs), "action": steps.get("action").transpose(0, 1)}, [B, S, n]
                ),
                "state": obs,
                "next": {
                    "agents": TensorDict({"observation": per_agent(next_obs)}, [B, S, n]),
                    "state": next_obs,
                    # the team reward: every agent's under reward.credit=shared, the only credit joint values take
                    "reward": nxt.get("reward")[..., 0].transpose(0, 1).unsqueeze(-1),
                    "done": flag("done"),
                    "terminated": flag("terminated"),
                },
            },
            batch_size=[B, S],
        )

    def direct_loss(self, td: TensorDictBase) -> torch.Tensor:
        """``QMixerLoss``'s arithmetic on the stacked networks directly: each replica's mean squared TD error
        of Q_tot ``[S]``, differentiable in the online networks and mixer."""
        S, n = self.group_shape
        B = td.batch_size[0]
        G = S * n
        per_agent = lambda x: x.transpose(0, 1).unsqueeze(1).expand(S, n, B, x.shape[-1]).reshape(G, B, x.shape[-1])
        state, next_state = td.get("state"), td.get(("next", "state"))  # [B, S, obs]: every agent's observation
        action = td.get(("agents", "action")).permute(1, 2, 0).reshape(G, B, 1)
        online = flat(self.qnet.params(), 2)
        chosen = q_from_heads(dueling_forward(online, per_agent(state))).gather(-1, action)  # [G, B, 1]
        with torch.no_grad():
            target = flat(self.target_params(), 2)
            best_next = q_from_heads(dueling_forward(target, per_agent(next_state))).amax(-1, keepdim=True)
            if self.cfg.name == "vdn":  # no parameters
                next_tot = self._mix(best_next, next_state)
            else:
                with self.loss.target_mixer_network_params.to_module(self.loss.mixer_network):
                    next_tot = self._mix(best_next, next_state)
            nxt = td.get("next")
            y = nxt.get("reward") + self.cfg.gamma * (~nxt.get("terminated")).float() * next_tot  # [B, S, 1]
        tot = self._mix(chosen, state)
        return (tot - y).pow(2).squeeze(-1).mean(0)

    def _mix(self, chosen: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Q_tot ``[B, S, 1]`` of agents' values ``[G, B, 1]`` (G = S·n, replica-major) under the mixer's
        current parameters."""
        S, n = self.group_shape
        q = chosen.view(S, n, -1).permute(2, 0, 1).unsqueeze(-1)  # [B, S, n, 1]
        mixer = self.mixer
        return mixer(q) if self.cfg.name == "vdn" else mixer(q, state)


class TeamUpdate(DQNUpdate):
    """One gradient step of every replica's team value (``algo.update``: ``direct``, the team loss from the
    stacked networks' own forward and the mixer, or ``torchrl``, TorchRL's ``QMixerLoss``); the memory keeps
    no TD targets."""

    def __init__(self, learners: JointQLearners):
        super().__init__(learners)
        self.name = learners.cfg.update

    def update(self, sample: TensorDictBase | None = None) -> torch.Tensor:
        """Returns each replica's loss ``[S]`` repeated for its agents, ``[S, n]`` (detached)."""
        learners = self.learners
        td = learners.sample() if sample is None else sample
        learners.optimizer.zero_grad(set_to_none=True)
        if self.name == "direct":
            per_replica = learners.direct_loss(td)
            per_replica.sum().backward()  # replica r's parameters enter only its own term
        else:
            loss = learners.loss(td)["loss"]  # the mean over [batch, S]
            per_replica = td.get("td_error").squeeze(-1).mean(0)  # QMixerLoss's squared TD errors [batch, S]
            # × S: the gradient of replica r's parameters is that of its own minibatch mean, whatever S is
            (loss * learners.group_shape[0]).backward()
        learners.optimizer.step()
        return per_replica.detach().unsqueeze(-1).expand(learners.group_shape)
