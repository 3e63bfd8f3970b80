"""The training loop: S independent replicas × n independent learners, in lockstep.

Each env step: ε-greedy actions of every agent → one step of all S worlds (finished worlds reset) → the
step into the replay memory → one update of every agent (once ``learning_starts`` steps are stored) →
bookkeeping of finished episodes → periodic logs, greedy evaluations and checkpoints.

Replicas are the S worlds of one batched env, each with its own networks, memory and exploration noise;
they share nothing but the clock, so each is statistically one separate run of the paper's protocol. A
replica that has finished its ``train.episodes`` episodes is *frozen*: its networks are taken as they were
at its last counted episode. With ``train.retire_finished`` (the default) it then leaves the batch: the
worlds and learners of the others move into a smaller env and learner group (``BoxPushEnv.subset``,
``IQLearners.subset``), so the run's tail costs what its live replicas cost, not what all S cost. Without
it, a finished replica keeps stepping in lockstep (later episodes neither recorded nor logged), as the
runs of ``docs/reproduction.md`` did. The run ends when every replica has finished. ``self.live`` maps the
env's worlds and the learners' replicas to replica numbers; everything recorded is by replica number.

Around the loop, each in its own module: whose run a folder holds and whether it may start or resume there
(``run_folder.py``), the greedy test episodes (``greedy_evaluation.py``), the records and TensorBoard
(``logging.py``), checkpoints and the folder lock (``checkpoint.py``), memory checks (``resources.py``).

Resume: a checkpoint holds everything that determines the future (networks, targets, Adam, replay memory,
ε and target counters, RNG states, the exact box states of the worlds, episode accumulators), so a run that
is killed and resumed from its folder continues bit for bit as if it had not been interrupted.
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from ..config import EVAL_SEED_OFFSET, RunConfig
from ..env import BoxPushEnv
from ..env.boxpush_env import INFO_FLAGS, INFO_KEYS, INFO_MOTION
from ..learners.iql import NumericalError
from ..learners.qnet import PARAM_NAMES, StackedDuelingQNet
from ..learners.registry import learner_device, make_learners
from . import checkpoint as ckpt
from . import loggers
from .greedy_evaluation import evaluate_greedy
from .layout import EPISODES_FILE, RESULT_FILE
from .logging import EpisodeRecords, Scalars, flatten_config, mean_and_se
from .resources import require_memory, training_memory
from .run_folder import (
    check_folder_without_checkpoint,
    concrete_update,
    config_diffs,
    readable_json,
    refuse_other_configuration,
    write_run_file,
)

# the env's per-step info summed over each episode, in the order of the accumulator's columns (``acc``;
# checkpoints store them with these names, ``acc_keys``)
SUMMED = INFO_KEYS + INFO_FLAGS + INFO_MOTION


STOP_SIGNALS = (
    signal.SIGTERM,
    signal.SIGINT,
    signal.SIGUSR2,
)  # SIGUSR2: what submitit asks Slurm to send before a time limit


class _Clock:
    """This session's work and wall time, counted over the replicas that did it (for rates and result.json)."""

    def __init__(self):
        self.t0 = self.t_log = time.perf_counter()
        self.replica_steps = self.replica_updates = 0
        self.logged = (0, 0)  # (replica_steps, replica_updates) at the last TensorBoard write


def flushing_denormals() -> bool:
    """Whether this thread's float unit flushes subnormals to zero now (torch sets it, but cannot report it)."""
    return bool(torch.tensor(1e-40, dtype=torch.float32) * 2 == 0)


class Trainer:
    def __init__(
        self,
        cfg: RunConfig,
        run_dir: Path,
        log=print,
        meta: dict | None = None,
        on_evaluation: Callable[[int, float], None] | None = None,
    ):
        """``on_evaluation(step, score)`` is called after each periodic greedy evaluation with the mean score
        of the replicas still training; an exception it raises stops the run there (the design search's pruner)."""
        self.cfg, self.run_dir, self.log = cfg, Path(run_dir), log
        self.on_evaluation = on_evaluation
        # before anything is allocated or written: a run too large for this machine, or on a device it lacks,
        # stops here
        learner_device(cfg.train.device)
        require_memory(
            training_memory(cfg),
            "this run",
            "use fewer replicas (train.n_seeds) or agents (env.n_agents), or a smaller algo.buffer_size",
        )
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._lock = ckpt.RunLock(self.run_dir)  # one process per run folder
        try:
            self._init(meta or {})
        except BaseException:
            self._lock.release()
            raise

    def _init(self, meta: dict) -> None:
        if self.cfg.train.threads:  # (before auto's timing, which depends on it)
            torch.set_num_threads(self.cfg.train.threads)
        self.cfg, self.update_choice = concrete_update(self.cfg, self.run_dir)
        cfg = self.cfg
        ckpt.remove_stale_temporaries(self.run_dir)  # left by killed writes; safe now that we hold the lock
        found = ckpt.find_checkpoint(self.run_dir, warn=self.log)
        self.finished_result = None
        if found is None:
            self.finished_result = check_folder_without_checkpoint(self.run_dir, cfg)
        # Adam moments of parameters whose gradient is (nearly) always 0 decay into subnormal floats, which
        # this CPU handles about 50x slower: at env step 20,000 of an 8-agent run 8 % of them were subnormal
        # and an update took 4x as long. Flushing them to 0 (FTZ/DAZ) changes no value above 1.2e-38.
        # (process-wide: restored when run() returns, so that code run after training is not left flushing)
        self._flushed_before = flushing_denormals()
        torch.set_flush_denormal(cfg.train.flush_denormal)
        S, n = cfg.train.n_seeds, cfg.env.n_agents
        self.S, self.n = S, n
        torch.manual_seed(cfg.seed)  # networks' init, exploration coins and replay sampling
        self.env = BoxPushEnv(cfg.env, cfg.run_reward, batch_size=S, seed=cfg.seed, task=cfg.task)
        self.learners = make_learners(cfg.algo, (S, n), cfg.env.obs_size, device=cfg.train.device)
        self.live = torch.arange(S)  # the replica number of each env world / learner replica
        self.step = 0
        self.steps_spent = False  # the env-step budget (train.env_steps) is used up: every replica is frozen
        self.updates = 0
        self.episodes = torch.zeros(S, dtype=torch.int64)
        self.acc = torch.zeros(S, len(SUMMED), dtype=torch.float64)
        self.agent_acc = torch.zeros(S, n, dtype=torch.float64)  # each agent's own return (its reward's sum)
        # each replica's networks as it finished, kept on the CPU (where the final evaluation and the files go)
        self.final = {k: torch.zeros_like(getattr(self.learners.qnet, k), device="cpu") for k in PARAM_NAMES}
        self.final_step = torch.zeros(S, dtype=torch.int64)
        resumed, self.resumed_from, self._current_readable = found if found is not None else (None, None, True)
        fresh = resumed is None and self.finished_result is None
        if (
            fresh
        ):  # a fresh start of this folder's own run: drop records and events of an attempt that never checkpointed
            for folder in (loggers.TENSORBOARD_DIR, loggers.CSV_DIR):
                shutil.rmtree(self.run_dir / folder, ignore_errors=True)
        self.records = EpisodeRecords(self.run_dir / EPISODES_FILE, fresh=fresh)
        try:
            if resumed is not None:
                self._restore(resumed)
            write_run_file(self.run_dir, self.cfg, meta, self.update_choice)
            # (a finished run only reports its result: no tracker run is opened for it)
            self.logger = (
                None
                if self.finished_result is not None
                else loggers.open_logger(cfg.logger, self.run_dir, cfg.name, self.step if resumed else None)
            )
        except BaseException:
            self.records.close()
            raise
        self.scalars = Scalars(self.logger, S)
        if resumed is not None:
            self.scalars.load_state_dict(resumed["scalars"])
        self.resumed = resumed is not None
        self._saved_at = self.step if self.resumed else None
        self._last_checkpoint = self.resumed_from  # the newest readable one

    # ------------------------------------------------------------------ state
    @property
    def frozen(self) -> torch.Tensor:
        done = self.episodes >= self.cfg.train.episodes
        return torch.ones_like(done) if self.steps_spent else done

    def _freeze_at_step_budget(self) -> None:
        """At the last step of ``train.env_steps``: snapshot every replica still training (as a replica's last
        episode does, at the step it ends); every replica is frozen from now on."""
        live = self.live
        rows = (self.episodes[live] < self.cfg.train.episodes).nonzero().squeeze(-1)
        for k in PARAM_NAMES:
            self.final[k][live[rows]] = getattr(self.learners.qnet, k).detach()[rows.to(self.learners.device)].cpu()
        self.final_step[live[rows]] = self.step
        self.steps_spent = True

    def _state(self) -> dict:
        return {
            "config": asdict(self.cfg),
            "step": self.step,
            "updates": self.updates,
            "episodes": self.episodes.clone(),
            "acc": self.acc.clone(),
            "acc_keys": SUMMED,
            "agent_acc": self.agent_acc.clone(),
            "final": {k: v.clone() for k, v in self.final.items()},
            "final_step": self.final_step.clone(),
            "live": self.live.clone(),
            "learners": self.learners.state_dict(),
            "env": self.env.world_state(),
            "torch_rng": torch.get_rng_state(),
            "records": self.records.sync(),
            "scalars": self.scalars.state_dict(),
        }

    def _restore(self, state: dict) -> None:
        refuse_other_configuration(self.run_dir, config_diffs(state["config"], asdict(self.cfg)))
        self.step, self.updates = state["step"], state["updates"]
        self.steps_spent = bool(self.cfg.train.env_steps) and self.step >= self.cfg.train.env_steps
        self.episodes.copy_(state["episodes"])
        if tuple(state["acc_keys"]) != SUMMED:  # a change of SUMMED changes the checkpoint format
            raise ckpt.CheckpointError(
                f"{self.resumed_from} sums other episode terms ({', '.join(state['acc_keys'])}) than this "
                "release; resume it with the release that wrote it, or start the run in a new folder"
            )
        self.acc.copy_(state["acc"])
        self.agent_acc.copy_(state["agent_acc"])
        for k in PARAM_NAMES:
            self.final[k].copy_(state["final"][k])
        self.final_step.copy_(state["final_step"])
        self.live = state["live"].clone()
        if len(self.live) < self.S:  # saved after replicas retired: rebuild at the live size, then load
            cfg = self.cfg
            self.env = BoxPushEnv(cfg.env, cfg.run_reward, batch_size=len(self.live), task=cfg.task)
            # a private generator: initialising parameters that the checkpoint overwrites must not touch the RNG
            self.learners = make_learners(
                cfg.algo,
                (len(self.live), self.n),
                cfg.env.obs_size,
                generator=torch.Generator(),
                device=cfg.train.device,
            )
        self.learners.load_state_dict(state["learners"])
        self.env.load_world_state(state["env"])
        torch.set_rng_state(state["torch_rng"])
        self.records.resume(state["records"])
        self.log(
            f"resumed from {self.resumed_from} at env step {self.step:,} "
            f"({int(self.episodes.clamp(max=self.cfg.train.episodes).sum()):,} episodes done)"
        )

    def save(self) -> Path:
        path = ckpt.save_checkpoint(self._state(), self.run_dir, current_readable=self._current_readable)
        self._current_readable, self._saved_at, self._last_checkpoint = (
            True,
            self.step,
            path,
        )  # just written and fsynced
        return path

    # ------------------------------------------------------------------ loop
    def _finish_episodes(self, done: torch.Tensor, lengths: torch.Tensor) -> int:
        """Record the episodes that just ended (``done``, ``lengths``: per env world) in replicas that still
        count; returns how many."""
        live = self.live
        rows = (done & ~self.frozen[live]).nonzero().squeeze(-1)
        self.episodes[live] += done.long()
        ended = live[rows]  # replica numbers
        if ended.numel():
            acc = self.acc[ended]
            episode = {
                "replica": ended,
                "episode": self.episodes[ended],
                "step": torch.full_like(ended, self.step),
                "length": lengths[rows],
                **{k: acc[:, j] for j, k in enumerate(SUMMED)},
                "agent_return_min": self.agent_acc[ended].amin(-1),
                "agent_return_max": self.agent_acc[ended].amax(-1),
            }
            episode["total_minus_rotation"] = episode["total"] - episode["rotation"]
            # the box's mean |ω| over the episode's steps
            episode["angular_speed"] = episode["angular_speed"] / episode["length"]
            self.scalars.add(ended, episode)
            self.records.write(episode)
            self._recent.extend(episode["total"].tolist())
            self._recent_score.extend(episode["score"].tolist())
            just_done = self.episodes[ended] == self.cfg.train.episodes
            newly, newly_rows = ended[just_done], rows[just_done]
            for k in PARAM_NAMES:  # snapshot replicas that just completed their budget
                self.final[k][newly] = (
                    getattr(self.learners.qnet, k).detach()[newly_rows.to(self.learners.device)].cpu()
                )
            self.final_step[newly] = self.step
        self.acc[live[done]] = 0
        self.agent_acc[live[done]] = 0
        return int(ended.numel())

    def _retire_finished(self) -> TensorDictBase:
        """Move the replicas still training into a smaller env and learner group; returns the observation
        to act on next."""
        keep = (~self.frozen[self.live]).nonzero().squeeze(-1)
        self.env = self.env.subset(keep.numpy())
        self.learners = self.learners.subset(keep)
        self.live = self.live[keep]
        return self.env.observe()

    def run(self) -> dict:
        try:
            return self._run()
        finally:  # whatever stops the run, keep the TensorBoard events and records written so far
            self._restore_handlers()
            torch.set_flush_denormal(self._flushed_before)
            if self.logger is not None:
                self.logger.close()
            self.records.close()
            self._lock.release()

    # ------------------------------------------------------------------ signals
    def _install_handlers(self) -> None:
        """SIGTERM, SIGINT and SIGUSR2 only set a flag; the loop acts on it at the next step boundary."""
        self._stop, self._previous = None, {}
        if threading.current_thread() is not threading.main_thread():  # signal.signal works in the main thread only
            return

        def handler(signum, frame):
            self._stop = signum

        for s in STOP_SIGNALS:
            self._previous[s] = signal.signal(s, handler)

    def _restore_handlers(self) -> None:
        for s, h in getattr(self, "_previous", {}).items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)  # None: a handler not set from Python
        self._previous = {}

    def _stop_on_signal(self, bar) -> None:
        """Checkpoint, say so in one line, then hand SIGUSR2 to the handler it replaced (submitit's requeue)
        or exit with 128 + the signal number."""
        signum = self._stop
        path = self.save() if self._saved_at != self.step else self.run_dir / ckpt.CHECKPOINT
        bar.close()
        previous = self._previous.get(signum)
        self._restore_handlers()
        self.log(
            f"boxpush: stopped by {signal.Signals(signum).name} at env step {self.step:,}; checkpoint {path}; "
            "run the same command again to resume"
        )
        sys.stdout.flush()
        if signum == signal.SIGUSR2 and callable(previous):
            previous(signum, None)
        raise SystemExit(128 + signum)

    def _run(self) -> dict:
        cfg, tc = self.cfg, self.cfg.train
        S, n = self.S, self.n
        self.log(f"run folder: {self.run_dir}")
        result_file = self.run_dir / RESULT_FILE
        if self.finished_result is not None:  # finished, its checkpoints deleted: report, never retrain
            self.log(f"already finished: {result_file} (its checkpoints are gone; the result and networks are kept)")
            return self.finished_result
        if (
            self.resumed
            and bool(self.frozen.all())
            and readable_json(result_file)
            and (self.run_dir / ckpt.FINAL).exists()
        ):
            # a finished run (e.g. a sweep job run again): nothing to do, report what it found
            self.log(f"already finished: {result_file}")
            return json.loads(result_file.read_text())
        update = getattr(self.learners, "update_kind", None)
        self.log(
            f"task: {cfg.task.name}, team size n={n}, replicas S={S}, seed={cfg.seed}, reward: "
            f"C_d={cfg.reward.distance} C_r={cfg.reward.rotation}"
            + (
                f" w_d={cfg.reward.potential_distance} w_q={cfg.reward.potential_orientation}"
                if cfg.reward.shaped
                else ""
            )
            + f" credit={cfg.reward.credit}, episodes per replica: {tc.episodes:,}"
            + (f", env-step budget: {tc.env_steps:,}" if tc.env_steps else "")
            + (f", update: {update}" if update else "")
        )
        td = self.env.observe() if self.resumed else self.env.reset()
        self._recent, self._recent_score = [], []
        bar = tqdm(  # episodes of all replicas, or env steps where the run has a step budget
            total=tc.env_steps or S * tc.episodes,
            initial=self.step if tc.env_steps else int(self.episodes.clamp(max=tc.episodes).sum()),
            unit="step" if tc.env_steps else "ep",
            disable=None if tc.progress else True,
            dynamic_ncols=True,
            file=sys.stderr,
        )
        steps0, self._loss = self.step, None
        self._clock = _Clock()
        self._install_handlers()
        while not bool(self.frozen.all()):
            self.learners.act(td)  # ε-greedy actions of every agent
            lengths = self.env.steps + 1  # (the env resets the counters of finished worlds)
            out, td = self.env.step_and_maybe_reset(td)  # one step of every world
            self.step += 1
            self._clock.replica_steps += len(self.live)
            self.learners.observe(out)  # into the replay memory; ε and target counter
            if self.learners.ready():
                self._learn()  # one update of every agent, NaN guard
            recorded = self._record(out, lengths)  # reward sums, finished episodes
            if tc.env_steps and self.step == tc.env_steps:  # (after the record: an episode ending now counts)
                self._freeze_at_step_budget()
            bar.update(1 if tc.env_steps else recorded)
            if tc.retire_finished and bool(self.frozen[self.live].any()) and not bool(self.frozen.all()):
                td = self._retire_finished()  # finished replicas leave the batch
            self._periodic(bar)  # TensorBoard, greedy evaluation, checkpoint
            if self._stop is not None:  # a stop signal arrived during this step
                self._stop_on_signal(bar)
        self._restore_handlers()
        bar.close()
        return self._finish(time.perf_counter() - self._clock.t0, steps0, self._clock.replica_steps)

    # ------------------------------------------------------------------ the step's parts
    def _learn(self) -> None:
        """One gradient step of every agent; stops the run on a non-finite loss of a replica still training
        (a frozen replica's snapshot is safe)."""
        per_agent = self._loss = self.learners.update()
        self.updates += 1
        self._clock.replica_updates += len(self.live)
        training = ~self.frozen[self.live, None]
        if not bool((torch.isfinite(per_agent) | ~training).all()):
            row, agent = (~torch.isfinite(per_agent) & training).nonzero()[0].tolist()
            kept = (
                f"the last good checkpoint is {self._last_checkpoint} (env step {self._saved_at:,})"
                if self._last_checkpoint is not None
                else "no checkpoint was written before it"
            )
            raise NumericalError(
                f"non-finite loss at env step {self.step} in replica {int(self.live[row])}, agent {agent}; {kept}"
            )

    def _record(self, out: TensorDictBase, lengths: torch.Tensor) -> int:
        """Add the step's reward terms to each replica's episode sums and record the episodes that ended;
        returns how many were recorded."""
        info = out["next", "info"]
        self.acc.index_add_(0, self.live, torch.cat([info[k].double() for k in SUMMED], -1))
        self.agent_acc.index_add_(0, self.live, out["next", "agents", "reward"][..., 0].double())
        done = out["next", "done"].squeeze(-1)
        return self._finish_episodes(done, lengths) if bool(done.any()) else 0

    def _periodic(self, bar) -> None:
        """What happens every so many env steps: TensorBoard scalars and the progress bar, a greedy
        evaluation, a checkpoint."""
        cfg, tc = self.cfg, self.cfg.train
        if self.step % tc.log_every_steps == 0:
            self._log_scalars(bar)
        if tc.eval_every_steps and self.step % tc.eval_every_steps == 0:
            ev = evaluate_greedy(
                self._qnet_on_cpu(),
                cfg.env,
                cfg.run_reward,
                tc.eval_episodes,
                cfg.seed + EVAL_SEED_OFFSET,
                task=cfg.task,
            )
            training = ~self.frozen[self.live]
            means = {}
            for key in ("score", "success", "length"):
                means[key], se = mean_and_se(ev[key][training] if bool(training.any()) else ev[key])
                self.logger.log_scalar(f"eval/{key}", means[key], self.step)
                if math.isfinite(se):  # (one replica left: no spread, and no NaN in TensorBoard)
                    self.logger.log_scalar(f"eval/{key}_se", se, self.step)
            if self.on_evaluation is not None:
                self.on_evaluation(self.step, means["score"])
        if tc.checkpoint_every_steps and self.step % tc.checkpoint_every_steps == 0:
            self.save()

    def _log_scalars(self, bar) -> None:
        clock, S, log = self._clock, self.S, self.logger.log_scalar
        now = time.perf_counter()
        self.scalars.flush(self.step)
        log("train/epsilon", self.learners.epsilon, self.step)
        training = ~self.frozen[self.live]
        per_agent = self._loss
        if per_agent is not None and len(per_agent) == len(training) and bool(training.any()):
            log("train/loss", per_agent[training].mean().item(), self.step)  # the latest update's
        # replica-steps and agent-updates per second, counted over the replicas that did them
        log("time/env_steps_per_s", (clock.replica_steps - clock.logged[0]) / (now - clock.t_log), self.step)
        log(
            "time/agent_updates_per_s",
            self.n * (clock.replica_updates - clock.logged[1]) / (now - clock.t_log),
            self.step,
        )
        clock.t_log, clock.logged = now, (clock.replica_steps, clock.replica_updates)
        recent = self._recent[-100 * S :]
        bar.set_postfix_str(
            f"return {sum(recent) / max(len(recent), 1):6.1f} "
            f"score {sum(self._recent_score[-100 * S :]) / max(len(recent), 1):5.1f} "
            f"eps {self.learners.epsilon:.2f} steps/s {clock.replica_steps / (now - clock.t0):,.0f}"
        )
        self._recent, self._recent_score = recent, self._recent_score[-100 * S :]

    # ------------------------------------------------------------------ results
    def _qnet_on_cpu(self) -> StackedDuelingQNet:
        """The learners' online networks where the test worlds run: themselves, or a CPU copy."""
        qnet = self.learners.qnet
        if self.learners.device.type == "cpu":
            return qnet
        return StackedDuelingQNet.from_params(
            {k: v.detach().cpu() for k, v in qnet.params().items()}, qnet.architecture()
        )

    def final_qnet(self) -> StackedDuelingQNet:
        return StackedDuelingQNet.from_params(self.final, self.learners.qnet.architecture())

    def _finish(self, seconds: float, steps0: int, replica_steps: int) -> dict:
        cfg, tc = self.cfg, self.cfg.train
        net = self.final_qnet()
        ev = evaluate_greedy(
            net, cfg.env, cfg.run_reward, tc.final_eval_episodes, cfg.seed + EVAL_SEED_OFFSET, task=cfg.task
        )
        final = {
            "format": ckpt.FINAL_FORMAT,
            "params": {k: v.clone() for k, v in self.final.items()},  # [S, n, ...]
            "architecture": net.architecture(),
            "n_agents": self.n,
            "n_seeds": self.S,
            "seed": cfg.seed,
            "obs_layout": cfg.env.obs_layout(),
            "env": asdict(cfg.env),
            "task": asdict(cfg.task),  # the task the networks were trained on
            "reward": asdict(cfg.run_reward),  # with the γ that shaped it: an env rebuilt from it rewards alike
            "name": cfg.name,
            "algo": cfg.algo.name,
            "final_score": ev["score"],
            "final_success": ev["success"],
            "final_length": ev["length"],
            "final_eval_episodes": tc.final_eval_episodes,
            "env_steps": self.final_step.clone(),
            "episodes": tc.episodes,
        }
        ckpt.atomic_save(final, self.run_dir / ckpt.FINAL)
        score_m, score_se = mean_and_se(ev["score"])
        result = {
            "name": cfg.name,
            "algo": cfg.algo.name,
            "n_agents": self.n,
            "n_seeds": self.S,
            "seed": cfg.seed,
            "task": cfg.task.name,
            "reward_rotation": cfg.reward.rotation,
            "reward_credit": cfg.reward.credit,
            "episodes": tc.episodes,
            "env_steps_budget": tc.env_steps,
            "final_score_mean": score_m,
            "final_score_se": score_se if math.isfinite(score_se) else None,  # one replica: none
            "final_scores": [round(x, 4) for x in ev["score"].tolist()],
            "final_success_mean": ev["success"].mean().item(),
            "env_steps": self.step,
            "env_steps_this_session": self.step - steps0,
            "replica_steps_this_session": replica_steps,
            "wall_seconds_this_session": round(seconds, 1),
            "networks": str((self.run_dir / ckpt.FINAL).resolve()),
        }
        tmp = self.run_dir / ".result.json.tmp"
        tmp.write_text(json.dumps(result, indent=2))
        tmp.replace(self.run_dir / RESULT_FILE)  # atomic: a reader never sees half a result
        self.logger.log_scalar("final/score", score_m, self.step)
        loggers.log_final(
            self.logger,
            flatten_config(asdict(cfg)),
            {"final/score_mean": score_m, "final/score_se": score_se, "final/success": result["final_success_mean"]},
            self.step,
        )
        self.save()
        spread = f" ± {score_se:.1f}" if math.isfinite(score_se) else " (one replica: no standard error)"
        self.log(
            f"final greedy score over {tc.final_eval_episodes} episodes per replica: "
            f"{score_m:.1f}{spread} (replicas: {', '.join(f'{x:.0f}' for x in ev['score'].tolist())})"
        )
        self.log(f"final networks: {self.run_dir / ckpt.FINAL}; {loggers.where(cfg.logger, self.run_dir)}")
        return result
