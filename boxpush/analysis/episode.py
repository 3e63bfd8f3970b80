"""Fig. 3 (a greedy trajectory with motion traces) and GIF/MP4 videos of greedy episodes of a trained run.

Both replay one greedy episode of one replica's networks from the exact start pose (no jitter; a moving
target at its nominal pose), so the picture is the policy itself, reproducible from the run folder alone.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from ..env import BoxPushEnv, EnvConfig, RewardConfig  # noqa: E402
from ..env.boxpush_env import INFO_FLAGS, INFO_KEYS  # noqa: E402
from ..env.geometry import box_corners  # noqa: E402
from ..env.task import TaskConfig  # noqa: E402
from ..errors import BoxpushError  # noqa: E402
from ..learners.greedy import greedy_actions  # noqa: E402
from ..learners.qnet import StackedDuelingQNet  # noqa: E402
from ..training.checkpoint import load_final  # noqa: E402
from .task_layout import draw_bodies, frame_arena  # noqa: E402


def replica_team(run_dir: Path, replica: int | None = None):
    """(env config, task, reward config, network of one replica [1, n], replica index, its final score)."""
    final = load_final(run_dir)
    scores = final["final_score"]
    r = int(torch.argmax(scores)) if replica is None else replica
    if not 0 <= r < final["n_seeds"]:
        raise ValueError(f"replica {r} outside 0..{final['n_seeds'] - 1}")
    net = StackedDuelingQNet.from_params({k: v[r : r + 1] for k, v in final["params"].items()}, final["architecture"])
    reward = RewardConfig(**final["reward"]) if final["reward"] else RewardConfig()
    return EnvConfig(**final["env"]), TaskConfig(**final["task"]), reward, net, r, float(scores[r])


def greedy_episode(env_cfg: EnvConfig, task: TaskConfig, reward: RewardConfig, net: StackedDuelingQNet) -> dict:
    """Poses ``[T + 1, 3]``, actions ``[T, n]`` and per-step info of one greedy episode from the start pose."""
    still = ("start.jitter_px", "start.jitter_deg", "target.jitter_px", "target.jitter_deg")
    task = task.updated(dict.fromkeys(still, 0.0))  # the start and a moving target at the task's own poses
    env = BoxPushEnv(env_cfg, reward, batch_size=1, seed=0, task=task)
    td = env.reset()
    pose = lambda: np.array([*env.physics.position[0], env.physics.angle[0]])
    poses, actions, infos = [pose()], [], []
    while True:
        a = greedy_actions(net, td["agents", "observation"])
        td.set(("agents", "action"), a)
        td = env.step(td)
        nxt = td["next"]
        actions.append(a[0].numpy())
        infos.append({k: float(nxt["info", k]) for k in INFO_KEYS + INFO_FLAGS})
        poses.append(pose())
        if bool(nxt["done"]):
            break
        td = env.step_mdp(td)
    return {
        "env": env_cfg,
        "task": task,
        "poses": np.stack(poses),
        "actions": np.stack(actions),
        "info": infos,
        "score": infos[-1]["score"],
        "success": bool(infos[-1]["success"]),
    }


def trajectory_figure(run_dir: Path, path: Path, replica: int | None = None, every: int = 3) -> Path:
    env_cfg, task, reward, net, r, final_score = replica_team(run_dir, replica)
    ep = greedy_episode(env_cfg, task, reward, net)
    poses = ep["poses"]
    cfg = ep["env"]
    fig, ax = plt.subplots(figsize=(6.2, 6.2), dpi=120)
    frame_arena(ax, cfg.arena_size)
    draw_bodies(ax, task)
    steps = list(range(0, len(poses), max(1, every)))
    if steps[-1] != len(poses) - 1:
        steps.append(len(poses) - 1)
    w, l = task.box.size
    for k, t in enumerate(steps):
        alpha = 0.12 + 0.88 * (k + 1) / len(steps)
        c = box_corners(torch.tensor(poses[t, :2]), torch.tensor(poses[t, 2]), w, l).numpy()
        last = t == len(poses) - 1
        ax.add_patch(
            Polygon(
                c,
                closed=True,
                facecolor=(0.59, 0.37, 0.18, alpha if not last else 1.0),
                edgecolor=(0.3, 0.18, 0.08, alpha),
                lw=0.6,
            )
        )
    ax.plot(poses[:, 0], poses[:, 1], color="tab:green", lw=1.2, alpha=0.8, label="box centre")
    ax.plot(*poses[0, :2], "o", color="tab:green", ms=4)
    last = ep["info"][-1]
    outcome = (
        "target reached"
        if last["success"]
        else ("wall hit" if last["wall"] and len(poses) - 1 < cfg.max_steps else "time out")
    )
    ax.set_title(
        f"Greedy trajectory, n={net.group_shape[1]} agents (replica {r}): {outcome}, "
        f"score {ep['score']:.1f}\n{len(poses) - 1} steps, box drawn every {every} steps",
        fontsize=9,
    )
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


class VideoError(BoxpushError, RuntimeError):
    """An episode video could not be written; the message says which file and why, in one line."""


def save_video(frames: list[np.ndarray], path: Path, fps: int) -> list[Path]:
    """Write ``frames`` (RGB uint8 ``[H, W, 3]``) as ``path`` with suffix .gif and the same with suffix .mp4.

    The MP4 goes through imageio's ffmpeg plugin (the imageio-ffmpeg package, which ships its own ffmpeg
    binary) as H.264 in yuv420p, the pixel format common players decode. An MP4 that cannot be written
    raises ``VideoError`` (the GIF is then already complete) and leaves no partial MP4 behind.
    """
    import imageio.v2 as imageio

    gif, mp4 = Path(path).with_suffix(".gif"), Path(path).with_suffix(".mp4")
    imageio.mimsave(gif, frames, duration=1000 / fps, loop=0)
    try:
        # yuv420p needs even sides: macro_block_size=2 scales only odd ones, by a pixel (imageio's default,
        # 16, would also scale a 300-px frame to 304)
        with imageio.get_writer(
            mp4, format="FFMPEG", fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=2
        ) as writer:
            for frame in frames:
                writer.append_data(frame)
    # ImportError: imageio-ffmpeg is not installed (imageio loads the plugin at first use); OSError and
    # RuntimeError: ffmpeg missing, failing to start or failing to encode
    except (ImportError, OSError, RuntimeError) as exc:
        mp4.unlink(missing_ok=True)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VideoError(f"cannot write {mp4}: {first}") from exc
    return [gif, mp4]


def video(run_dir: Path, path: Path, replica: int | None = None, fps: int = 4, size: int = 400) -> list[Path]:
    """A GIF of one greedy episode at ``path`` and the same as an MP4 beside it (``save_video``)."""
    from ..env.render import render_frame

    env_cfg, task, reward, net, r, _ = replica_team(run_dir, replica)
    ep = greedy_episode(env_cfg, task, reward, net)
    frames = []
    fig = plt.figure(figsize=(size / 100, size / 100), dpi=100)
    for t in range(len(ep["poses"])):
        acts = ep["actions"][t] if t < len(ep["actions"]) else None
        img = render_frame(ep["env"], task, ep["poses"][t, :2], float(ep["poses"][t, 2]), acts, size=size)
        fig.clf()
        ax = fig.add_axes([0, 0, 1, 1])
        ax.imshow(img)
        ax.axis("off")
        if t > 0:
            i = ep["info"][t - 1]
            text = (
                f"step {t}\nR_dis {i['distance']:+.2f}\nR_rot {i['rotation']:+.3f}\n"
                f"R_col {i['collision'] + 0.0:+.0f}\nR_goal {i['goal']:.1f}"
            )
        else:
            text = "step 0"
        ax.text(
            0.98,
            0.98,
            text,
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7,
            family="monospace",
            bbox=dict(facecolor="white", alpha=0.8, edgecolor="none"),
        )
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    frames += [frames[-1]] * fps  # hold the last frame a second
    return save_video(frames, path, fps)
