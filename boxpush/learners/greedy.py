"""The greedy policy of evaluation, transfer and figures: stacked networks serving batches of test worlds.

Beside ``qnet.py`` rather than in it because it uses the compiled forward (``native.py``), which itself
reads ``qnet.py``'s parameter layout.
"""

from __future__ import annotations

import torch

from . import native
from .qnet import StackedDuelingQNet


def greedy_actions(qnet: StackedDuelingQNet, obs: torch.Tensor) -> torch.Tensor:
    """Greedy actions ``[B, n]`` for observations ``[B, n, obs]`` where B = E × (replicas), replica-minor.

    World b is served by replica ``b % R``: E test worlds per replica share that replica's networks (E = 1:
    one world per replica, as a transfer cell's one team per episode).
    """
    R = qnet.group_shape[0]
    B, n = obs.shape[:2]
    if B % R:
        raise ValueError(f"{B} worlds cannot be split evenly over {R} replicas")
    with torch.no_grad():
        if (
            len(qnet.group_shape) == 2
            and qnet.group_shape[1] == n
            and not native.unavailable_reason(qnet.hidden, qnet.n_actions)
        ):
            # the compiled forward where it builds: 1.4-1.8x the batched products for evaluation's batches
            G, E = qnet.n_groups, B // R
            rows = torch.arange(E).view(1, E) * G + torch.arange(G).view(G, 1)  # world e of network g
            q = native.dueling_q(qnet.params(), qnet.architecture(), obs.contiguous(), rows.contiguous())
            return q.argmax(-1).T.reshape(B, n)  # [G, E] -> [E, R, n] -> [B, n]
        q = qnet(obs.reshape(B // R, R, n, obs.shape[-1]))
    return q.argmax(-1).reshape(B, n)
