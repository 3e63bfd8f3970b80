"""``--help`` of the three commands: what each does, its own groups and keys (and no other command's), examples."""

import re
import subprocess
import sys
from dataclasses import fields

import helpers
import yaml

ROOT = helpers.ROOT


def help_of(script: str, *overrides: str) -> str:
    proc = helpers.run_script(script, *overrides, "--help", timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def section(text: str, title: str) -> list[str]:
    """The non-empty lines under ``== title ==`` up to the next blank line."""
    lines = text.splitlines()
    start = lines.index(f"== {title} ==") + 1
    end = next((k for k in range(start, len(lines)) if not lines[k].strip()), len(lines))
    return [line.strip() for line in lines[start:end]]


def groups_of(text: str) -> dict[str, set[str]]:
    """{group: its options} of a help text's "Config groups" section."""
    groups = {}
    for line in section(text, "Config groups (group=option)"):
        group, opts, _ = re.split(r"\s{2,}", line)
        groups[group] = {o.replace("(default)", "").strip() for o in opts.split("|")}
    return groups


def options(group: str) -> set[str]:
    return {p.stem for p in (ROOT / "conf" / group).glob("*.yaml")}


def test_plot_help_lists_every_command_with_what_it_draws():
    text = subprocess.run(
        [sys.executable, "plot.py", "--help"], cwd=ROOT, capture_output=True, text=True, timeout=60
    ).stdout
    from boxpush.analysis.cli import COMMANDS

    assert set(COMMANDS) == {"all", "curves", "trajectory", "video", "task"}
    for name, (what, _) in COMMANDS.items():
        # listed with the start of what it draws (argparse wraps the rest), and an example of it
        assert re.search(rf"^ {{4}}{name}\s+{re.escape(what.split()[0])} ", text, re.M), name
        assert f"  plot.py {name} " in text, name
    assert "Fig. 4" in text and "episode.mp4" in text and "evaluate.py" in text
    video = subprocess.run(
        [sys.executable, "plot.py", "video", "--help"], cwd=ROOT, capture_output=True, text=True, timeout=60
    ).stdout
    assert "--fps FPS" in video and "--pdf" not in video and "the MP4 goes beside it" in video


def test_evaluate_help_names_its_keys_and_no_training_group():
    text = help_of("evaluate.py")
    assert text.startswith("evaluate.py: the transfer matrix N_i^j")
    from boxpush.evaluation.schema import TransferConfig

    keys = {line.split("=")[0] for line in section(text, "Keys (key=value)")}
    assert keys == {f.name for f in fields(TransferConfig)}
    assert "python evaluate.py sources=[outputs/sweeps/<date>/<sweep>]" in text
    assert "conf/evaluate/default.yaml" in text
    for other in ("experiment", "reward:", "algo", "== Config ==", "is powered by Hydra"):
        assert other not in text, other


def test_train_help_names_its_groups_with_their_options_and_keys_that_exist():
    text = help_of("train.py")
    assert text.startswith("train.py: train a team of dueling-DQN agents")
    groups = groups_of(text)
    assert set(groups) == {
        "experiment",
        "task",
        "reward",
        "env",
        "algo",
        "train",
        "logger",
        "hydra/launcher",
    }  # not evaluate/
    for group, opts in groups.items():
        assert opts == options(group), f"conf/hydra/help/train.yaml lists other {group} options than conf/{group}/"
    defaults = {
        k: v
        for d in yaml.safe_load((ROOT / "conf" / "config.yaml").read_text())["defaults"]
        if isinstance(d, dict)
        for k, v in d.items()
    }
    assert f"experiment       {defaults['experiment']} (default) |" in text
    assert f"reward           {defaults['reward']} (default) |" in text
    assert f"task             {defaults['task']} (default) |" in text
    assert f"logger           {defaults['logger']} (default) |" in text

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from boxpush.config import register

    register()
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config")
    for line in section(text, "Main keys (key=value)"):
        key = line.split("=")[0]
        if not key.startswith("hydra."):
            assert OmegaConf.select(cfg, key) is not None, key
    assert "python train.py --cfg job" in text and "--hydra-help" in text
    assert "evaluate" not in text and "== Config ==" not in text


def test_design_help_names_its_groups_and_keys_that_exist():
    text = help_of("design.py")
    assert text.startswith("design.py: search designs")
    groups = groups_of(text)
    assert set(groups) == {"design", "hydra/launcher"}
    for group, opts in groups.items():
        assert opts == options(group), f"conf/hydra/help/design.yaml lists other {group} options than conf/{group}/"

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from boxpush.config import register

    register()
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("design_search")
    for line in section(text, "Main keys (key=value)"):
        key = line.split("=")[0]
        assert OmegaConf.select(cfg, key) is not None, key
    assert "study: reward_n8" in text and "python -m boxpush.design report" in text  # the composed default
