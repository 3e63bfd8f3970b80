"""Gymnasium spaces from TorchRL specs, so the adapters' spaces follow the env's specs instead of restating them."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from torchrl.data import Categorical, TensorSpec


def _numpy_dtype(dtype: torch.dtype) -> np.dtype:
    return torch.empty((), dtype=dtype).numpy().dtype


def spec_to_space(spec: TensorSpec) -> spaces.Space:
    """The Gymnasium space of a single TorchRL leaf spec.

    ``Categorical(n)`` of shape ``()`` becomes ``Discrete(n)`` (of shape ``(k,)``, ``MultiDiscrete``);
    a continuous spec (``Unbounded``, ``Bounded``) becomes a ``Box`` with the spec's own bounds, shape and
    dtype. Other spec kinds are refused rather than guessed at.
    """
    if isinstance(spec, Categorical):
        n = int(spec.space.n)
        if spec.shape == torch.Size([]):
            return spaces.Discrete(n)
        return spaces.MultiDiscrete(np.full(tuple(spec.shape), n, dtype=np.int64))
    if spec.domain == "continuous":
        dtype = _numpy_dtype(spec.dtype)
        low = spec.space.low.expand(spec.shape).numpy().astype(dtype)
        high = spec.space.high.expand(spec.shape).numpy().astype(dtype)
        return spaces.Box(low=low, high=high, shape=tuple(spec.shape), dtype=dtype)
    raise TypeError(f"no Gymnasium space for a {type(spec).__name__} spec")
