"""The box-pushing world for other RL libraries: PettingZoo and Gymnasium adapters over one world.

* :mod:`boxpush.adapters.pettingzoo_env` (``pip install -e ".[pettingzoo]"``): ``parallel_env(n_agents=…)``,
  a PettingZoo ``ParallelEnv``, and ``env(…)``, its AEC form.
* :mod:`boxpush.adapters.gymnasium_env` (``pip install -e ".[gymnasium]"``): ``BoxPushGymEnv``, one agent
  as a Gymnasium env, registered as ``"boxpush/BoxPush-v0"`` when the module is imported.

Both drive a :class:`~boxpush.env.BoxPushEnv` with ``batch_size=1`` (physics, rewards, specs, rendering and
seeding are its own); batched worlds stay with the TorchRL env. The modules are not imported here, so
``import boxpush.adapters`` needs neither optional library. What they do not support: docs/adapters.md.
"""
