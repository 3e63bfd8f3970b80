"""The transfer matrix: sampling rules, top-K, bad inputs, noise, and a tiny end-to-end run."""

import json
from pathlib import Path

import helpers
import pytest
import torch

from boxpush.env import BoxPushEnv, EnvConfig, task_preset
from boxpush.env.episodes import run_episodes
from boxpush.errors import ConfigError
from boxpush.evaluation.schema import TransferConfig
from boxpush.evaluation.sources import EvaluationError, Pool, top_k
from boxpush.evaluation.transfer import evaluate_transfer, sample_teams
from boxpush.learners.qnet import PARAM_NAMES, StackedDuelingQNet
from boxpush.training import checkpoint as ckpt

ROOT = helpers.ROOT


def fake_run(path: Path, n_agents: int, scores, seed=0, rotation=0.1, task=None, reward=None, **env_overrides) -> Path:
    """A final_networks.pt of untrained networks with the given per-replica scores (trained on ``task``, a
    name; None: a file from before the task layer, which records no task: the T); ``reward``: further reward keys."""
    torch.manual_seed(seed)
    env = EnvConfig(n_agents=n_agents, **env_overrides)
    net = StackedDuelingQNet((len(scores), n_agents), env.obs_size)
    from dataclasses import asdict

    path.mkdir(parents=True, exist_ok=True)
    ckpt.atomic_save(
        {
            "format": ckpt.FINAL_FORMAT,
            "params": {k: getattr(net, k).detach().clone() for k in PARAM_NAMES},
            "architecture": net.architecture(),
            "n_agents": n_agents,
            "n_seeds": len(scores),
            "seed": seed,
            "obs_layout": env.obs_layout(),
            "env": asdict(env),
            "reward": {"rotation": rotation, **(reward or {})},
            **({} if task is None else {"task": asdict(task_preset(task))}),
            "name": "fake",
            "final_score": torch.tensor(scores, dtype=torch.float64),
            "final_success": torch.zeros(len(scores)),
            "final_length": torch.zeros(len(scores)),
            "final_eval_episodes": 1,
            "env_steps": torch.zeros(len(scores)),
            "episodes": 1,
        },
        path / ckpt.FINAL,
    )
    return path


def test_j_up_to_i_draws_distinct_networks_and_j_above_i_includes_all():
    gen = torch.Generator().manual_seed(0)
    kept = torch.tensor([3, 7])
    replica, agents = sample_teams(kept, 5, 3, 500, gen)
    assert set(replica.tolist()) == {3, 7}
    assert all(len(set(row)) == 3 for row in agents.tolist()) and agents.max() < 5
    replica, agents = sample_teams(kept, 3, 7, 500, gen)
    assert all(set(row) == {0, 1, 2} for row in agents.tolist()) and agents.shape == (500, 7)
    # every network is equally likely to be left out when j < i
    _, agents = sample_teams(kept, 4, 3, 4000, gen)
    counts = torch.bincount(agents.flatten(), minlength=4).float() / 4000
    assert torch.allclose(counts, torch.full((4,), 0.75), atol=0.03)


def test_top_k_keeps_the_best_and_defaults_to_half():
    pool = Pool(2, {}, torch.tensor([10.0, 90.0, 50.0, 70.0, 20.0, 95.0]), [], {}, {}, {}, {}, {}, 6, torch.arange(6))
    assert top_k(pool, None).tolist() == [5, 1, 3]
    assert top_k(pool, 2).tolist() == [5, 1]
    with pytest.raises(EvaluationError, match="only 6 replicas"):
        top_k(pool, 7)
    # a published pool holds the best 3 of 6 in rank order: the default rule keeps all 3, as it kept them
    published = Pool(2, {}, torch.tensor([95.0, 90.0, 70.0]), [], {}, {}, {}, {}, {}, 6, torch.tensor([5, 1, 3]))
    assert top_k(published, None).tolist() == [0, 1, 2]
    with pytest.raises(EvaluationError, match="top_k=4 but training team size 2 holds only the 3 best of 6 replicas"):
        top_k(published, 4)


def test_published_kept_networks_give_the_matrix_of_their_runs(tmp_path):
    from boxpush.evaluation.kept import export_kept, main
    from boxpush.evaluation.sources import load_kept

    fake_run(tmp_path / "runs" / "n2", 2, [50.0, 90.0, 10.0, 70.0], seed=1)
    fake_run(tmp_path / "runs" / "n3", 3, [20.0, 30.0, 95.0, 40.0, 60.0, 80.0], seed=2)
    quiet = lambda *_: None
    cfg = dict(test_sizes=[1, 3], noise=[0.0, 0.2], episodes=12, seed=5)
    runs = evaluate_transfer(TransferConfig(sources=[str(tmp_path / "runs")], **cfg), log=quiet)
    # float32: the same networks, kept in the same order, so the same matrix to the last bit
    written = export_kept([tmp_path / "runs"], tmp_path / "f32", dtype="float32", log=quiet)
    assert [f.name for f in written] == ["kept_networks_n2.pt", "kept_networks_n3.pt"]
    kept = load_kept(written[1])
    assert kept["final_score"].tolist() == [95.0, 80.0, 60.0] and kept["replicas_available"] == 6
    assert kept["origins"] == [["n3", 2], ["n3", 5], ["n3", 4]]
    exact = evaluate_transfer(TransferConfig(sources=[str(tmp_path / "f32")], **cfg), log=quiet)
    for key in ("mean", "se", "ci95_low", "ci95_high", "success", "replica_mean"):
        assert torch.equal(exact[key].nan_to_num(-1), runs[key].nan_to_num(-1)), key
    assert exact["protocol"] == runs["protocol"]  # so their rows join a matrix of the runs (add_rows_from)
    # float16 (the default, via the command line): half the bytes, the parameters within float16's rounding
    assert main([str(tmp_path / "runs"), "--out", str(tmp_path / "f16")]) == 0
    small = load_kept(tmp_path / "f16" / "kept_networks_n3.pt")
    for name, p in small["params"].items():
        assert p.dtype == torch.float32 and torch.allclose(p, kept["params"][name], rtol=2**-10, atol=2**-24)
    assert (tmp_path / "f16" / "kept_networks_n3.pt").stat().st_size < 0.6 * written[1].stat().st_size
    rounded = evaluate_transfer(
        TransferConfig(sources=[str(tmp_path / "f16" / "kept_networks_n2.pt")], **cfg), log=quiet
    )
    assert rounded["protocol"]["top_k"] == {"2": 2} and rounded["protocol"]["replicas_available"] == {"2": 4}
    # refused: a published size beside its runs, more replicas than it holds, a damaged file
    with pytest.raises(EvaluationError, match="a published file is a size's whole pool"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "runs"), str(tmp_path / "f16")], **cfg), log=quiet)
    with pytest.raises(EvaluationError, match="size 2 holds only the 2 best of 4"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "f16")], top_k=4, **cfg), log=quiet)
    (tmp_path / "f16" / "kept_networks_n2.pt").write_bytes(b"not a file")
    with pytest.raises(EvaluationError, match="kept_networks_n2.pt is unreadable"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "f16")], **cfg), log=quiet)
    assert main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")]) == 2 and not (tmp_path / "x").exists()


def test_bad_sources_fail_clearly(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(EvaluationError, match="no trained runs"):
        evaluate_transfer(TransferConfig(sources=[str(empty)], test_sizes=[1]))
    fake_run(tmp_path / "a", 2, [50.0, 60.0])
    fake_run(tmp_path / "b", 3, [50.0, 60.0], obs_scalars=["alpha", "omega", "v"])
    with pytest.raises(EvaluationError, match="another observation layout"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "a"), str(tmp_path / "b")], test_sizes=[1]))
    with pytest.raises(EvaluationError, match=r"team size\(s\) \[4\]"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "a")], train_sizes=[2, 4], test_sizes=[1]))
    fake_run(tmp_path / "c", 3, [50.0, 60.0], rotation=0.0)
    with pytest.raises(EvaluationError, match="mix runs trained with different rotation weights"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "a"), str(tmp_path / "c")], test_sizes=[1]))
    res = evaluate_transfer(
        TransferConfig(
            sources=[str(tmp_path / "a"), str(tmp_path / "c")], rotation_weight=0.0, test_sizes=[1], episodes=2
        ),
        log=lambda *_: None,
    )
    assert res["protocol"]["train_sizes"] == [3]
    fake_run(tmp_path / "d", 3, [50.0, 60.0], reward={"credit": "difference"})
    with pytest.raises(
        EvaluationError, match=r"mix runs trained with different rewards \(they differ in reward.credit"
    ):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "a"), str(tmp_path / "d")], test_sizes=[1]))
    with pytest.raises(EvaluationError, match="top_k=5"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "a")], top_k=5, test_sizes=[1]))


def test_full_noise_scores_like_a_random_team(tmp_path):
    fake_run(tmp_path / "a", 3, [50.0, 60.0])
    res = evaluate_transfer(
        TransferConfig(sources=[str(tmp_path / "a")], test_sizes=[3], noise=[1.0], episodes=400, seed=1),
        log=lambda *_: None,
    )
    ours = res["mean"][0, 0, 0].item()
    env = BoxPushEnv(EnvConfig(n_agents=3), batch_size=400, seed=9)
    gen = torch.Generator().manual_seed(9)  # its own draws: the global RNG's state depends on the tests before
    rnd = run_episodes(env, lambda td: torch.randint(0, 6, (400, 3), generator=gen))["score"]
    se = (res["se"][0, 0, 0] ** 2 + (rnd.std() / 20) ** 2).sqrt().item()
    assert abs(ours - rnd.mean().item()) < 3.5 * se + 1e-6, (ours, rnd.mean().item(), se)


def test_same_seed_same_matrix(tmp_path):
    fake_run(tmp_path / "a", 2, [50.0, 60.0, 70.0])
    cfg = dict(sources=[str(tmp_path / "a")], test_sizes=[1, 3], noise=[0.0, 0.2], episodes=20)
    a = evaluate_transfer(TransferConfig(**cfg, seed=3), log=lambda *_: None)
    b = evaluate_transfer(TransferConfig(**cfg, seed=3), log=lambda *_: None)
    c = evaluate_transfer(TransferConfig(**cfg, seed=4), log=lambda *_: None)
    assert torch.equal(a["mean"], b["mean"]) and not torch.equal(a["mean"], c["mean"])


def evaluate_cli(*args, timeout=300):
    return helpers.run_script("evaluate.py", *args, timeout=timeout)


def test_cli_refuses_bad_input_without_leaving_results(tmp_path):
    out = tmp_path / "out"
    proc = evaluate_cli(f"sources=[{tmp_path / 'nothing'}]", f"output_dir={out}")
    assert proc.returncode != 0 and "does not exist" in proc.stderr and "Traceback" not in proc.stderr
    assert not list(out.glob("*.csv"))
    proc = evaluate_cli("sources=[x]", "episodes=1", f"output_dir={out}")
    assert proc.returncode != 0 and "episodes must be >= 2" in proc.stderr
    proc = evaluate_cli("sources=[x]", "nosie=[0.1]", f"output_dir={out}")
    assert proc.returncode != 0 and "nosie" in proc.stderr
    fake_run(tmp_path / "a", 2, [50.0, 60.0])
    proc = evaluate_cli(f"sources=[{tmp_path / 'a'}]", "output_dir=/proc/boxpush-cannot-write")
    assert proc.returncode == 2 and "cannot write to output folder" in proc.stderr


@pytest.mark.slow
def test_tiny_end_to_end_trains_two_sizes_and_writes_every_output(tmp_path):
    sweep = tmp_path / "sweep"
    proc = helpers.run_script(
        "train.py",
        "-m",
        "hydra/launcher=local",
        "env.n_agents=2,3",
        "train.n_seeds=2",
        "train.episodes=250",
        "algo.eps_steps=3000",
        "train.eval_every_steps=0",
        "seed=2",
        "train.final_eval_episodes=10",
        "train.progress=false",
        f"hydra.sweep.dir={sweep}",
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "transfer"
    proc = evaluate_cli(
        f"sources=[{sweep / 'summary.json'}]", "test_sizes=[1,2,3]", "episodes=40", "top_k=2", f"output_dir={out}"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    files = sorted(p.name for p in out.iterdir() if p.is_file())
    assert files == ["fig5.png", "heatmap_noise0.1.png", "heatmap_noise0.png", "transfer.csv", "transfer.json"]
    data = json.loads((out / "transfer.json").read_text())
    mean = torch.tensor(data["mean"])
    assert mean.shape == (2, 2, 3) and torch.tensor(data["se"]).shape == (2, 2, 3)
    assert data["protocol"]["train_sizes"] == [2, 3] and len(data["sources"]) == 2
    assert len((out / "transfer.csv").read_text().strip().splitlines()) == 1 + 2 * 2 * 3
    low, high = torch.tensor(data["ci95_low"]), torch.tensor(data["ci95_high"])  # top 2 replicas: an interval
    assert torch.tensor(data["replica_episodes"]).sum(-1).eq(40).all()
    assert (low <= mean + 1e-9).all() and (mean <= high + 1e-9).all() and (low >= 0).all() and (high <= 100).all()
    # trained networks beat random ones on the diagonal (i = j = 2 and 3, no noise); an untrained
    # network is a fixed policy that can be lucky, so the random side pools 8 of them per size
    random = evaluate_transfer(
        TransferConfig(
            sources=[
                str(fake_run(tmp_path / "r2", 2, [0.0] * 8)),
                str(fake_run(tmp_path / "r3", 3, [0.0] * 8, seed=1)),
            ],
            test_sizes=[2, 3],
            noise=[0.0],
            episodes=80,
            top_k=8,
        ),
        log=lambda *_: None,
    )
    trained_diag = [mean[0, 0, 1].item(), mean[0, 1, 2].item()]
    random_diag = [random["mean"][0, 0, 0].item(), random["mean"][0, 1, 1].item()]
    print("diagonal scores trained", trained_diag, "random networks", random_diag)
    assert sum(trained_diag) > sum(random_diag) + 20


def test_a_cell_depends_on_its_own_sources_and_seed_only(tmp_path):
    # Sizes 1 and 3 are added around size 2: before and after it in train-size order, so a cell whose draws
    # depended on the position or the number of sources would see other teams, starts and noise here.
    fake_run(tmp_path / "a", 2, [50.0, 60.0, 70.0])
    fake_run(tmp_path / "b", 1, [50.0, 60.0], seed=1)
    fake_run(tmp_path / "c", 3, [50.0, 60.0], seed=2)
    cfg = dict(test_sizes=[2, 3], noise=[0.3, 1.0], episodes=8, seed=5, top_k=2)  # 2 kept: an interval per cell
    alone = evaluate_transfer(TransferConfig(sources=[str(tmp_path / "a")], **cfg), log=lambda *_: None)
    more = evaluate_transfer(TransferConfig(sources=[str(tmp_path / s) for s in "abc"], **cfg), log=lambda *_: None)
    assert more["protocol"]["train_sizes"] == [1, 2, 3]
    assert alone["mean"].gt(0).any(), "every episode scored 0: the comparison below would show nothing"
    assert not alone["ci95_low"].isnan().any()
    # the per-replica means, weighted by their episodes, give back each cell's mean
    n = alone["replica_episodes"]  # [i, j, K]
    assert (n.sum(-1) == 8).all() and alone["replica_mean"].shape == (2, 1, 2, 2)
    pooled = (alone["replica_mean"].nan_to_num() * n).sum(-1) / 8
    assert torch.allclose(pooled, alone["mean"], atol=1e-12)
    for key in ("mean", "se", "ci95_low", "ci95_high", "success"):
        assert torch.equal(more[key][:, 1], alone[key][:, 0]), key
    # the same holds for the other axes: a cell does not depend on which other test sizes or noise levels run
    part = evaluate_transfer(
        TransferConfig(sources=[str(tmp_path / "a")], **{**cfg, "test_sizes": [3], "noise": [1.0]}), log=lambda *_: None
    )
    assert torch.equal(part["mean"][0, 0, 0], alone["mean"][1, 0, 1])


def test_rows_added_from_an_earlier_evaluation_are_the_rows_a_joint_evaluation_computes(tmp_path, monkeypatch):
    from boxpush.evaluation.entry import write_outputs

    fake_run(tmp_path / "a", 1, [50.0, 60.0, 70.0, 80.0])
    fake_run(tmp_path / "b", 2, [50.0, 60.0], seed=1)  # one kept replica: a shorter replica axis, padded
    fake_run(tmp_path / "c", 3, [50.0, 60.0, 70.0, 80.0], seed=2)
    cfg = dict(test_sizes=[1, 3], noise=[0.0, 0.5], episodes=8, seed=5)
    quiet = lambda *_: None
    joint = evaluate_transfer(TransferConfig(sources=[str(tmp_path / s) for s in "abc"], **cfg), log=quiet)
    write_outputs(
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / s) for s in "ac"], **cfg), log=quiet),
        tmp_path / "earlier",
    )
    earlier = str(tmp_path / "earlier" / "transfer.json")
    said = []
    merged = evaluate_transfer(
        TransferConfig(sources=[str(tmp_path / "b")], add_rows_from=[earlier], **cfg), log=said.append
    )
    assert (
        merged["protocol"]["train_sizes"] == [1, 2, 3] and merged["replica_mean"].shape == joint["replica_mean"].shape
    )
    assert merged["replica_mean"][..., 1:, :].isnan().any() and not joint["ci95_low"][:, [0, 2]].isnan().any()
    for key in ("mean", "se", "ci95_low", "ci95_high", "success", "replica_mean", "replica_episodes"):
        torch.testing.assert_close(merged[key], joint[key], rtol=0, atol=0, equal_nan=True, msg=key)
    as_json = lambda x: json.loads(json.dumps(x))
    assert as_json(merged["kept_replicas"]) == as_json(joint["kept_replicas"])
    assert merged["protocol"]["rows_from"] == {"1": earlier, "2": "evaluated", "3": earlier}
    assert merged["sources"] == joint["sources"]
    assert any("training size 1: row from" in line for line in said)
    # a size evaluated here replaces the earlier file's row; the earlier file's other rows are kept
    again = evaluate_transfer(
        TransferConfig(sources=[str(tmp_path / "a")], add_rows_from=[earlier], **cfg), log=said.append
    )
    assert again["protocol"]["rows_from"]["1"] == "evaluated" and torch.equal(again["mean"], joint["mean"][:, [0, 2]])
    # a merged file used again: its rows keep the file they were evaluated in
    write_outputs(merged, tmp_path / "merged")
    twice = str(tmp_path / "merged" / "transfer.json")
    chain = evaluate_transfer(TransferConfig(sources=[str(tmp_path / "c")], add_rows_from=[twice], **cfg), log=quiet)
    assert chain["protocol"]["rows_from"] == {"1": earlier, "2": twice, "3": "evaluated"}
    torch.testing.assert_close(chain["replica_mean"], joint["replica_mean"], rtol=0, atol=0, equal_nan=True)
    assert "world_unchecked" not in chain["protocol"]
    # a file that does not record its world (an older one): its rows are marked, in every later merge too
    old = json.loads(Path(earlier).read_text())
    del old["protocol"]["world"]
    (tmp_path / "old_world.json").write_text(json.dumps(old))
    unchecked = evaluate_transfer(
        TransferConfig(sources=[str(tmp_path / "b")], add_rows_from=[str(tmp_path / "old_world.json")], **cfg),
        log=said.append,
    )
    assert unchecked["protocol"]["world_unchecked"] == [1, 3] and any("does not record its world" in x for x in said)
    # rows from another protocol, world, top_k rule or a second file with the same size are refused before
    # the first cell is played
    import boxpush.evaluation.transfer as transfer

    monkeypatch.setattr(transfer, "run_episodes", lambda *a, **k: pytest.fail("a cell was played before the refusal"))
    for change, message in [
        ({"episodes": 9}, "episodes = 8, this evaluation 9"),
        ({"noise": [0.0]}, "noise"),
        ({"seed": 6}, "seed"),
        ({"top_k": 1}, "keeps 2 of 4 replicas of size 1; this evaluation's top_k=1 keeps 1"),
    ]:
        with pytest.raises(EvaluationError, match=message):
            evaluate_transfer(
                TransferConfig(sources=[str(tmp_path / "b")], add_rows_from=[earlier], **{**cfg, **change}), log=quiet
            )
    fake_run(tmp_path / "wall", 2, [50.0, 60.0], on_wall="continue")
    with pytest.raises(EvaluationError, match="another world.*on_wall"):
        evaluate_transfer(TransferConfig(sources=[str(tmp_path / "wall")], add_rows_from=[earlier], **cfg), log=quiet)
    with pytest.raises(EvaluationError, match="training size 1 is in both"):
        evaluate_transfer(
            TransferConfig(sources=[str(tmp_path / "b")], add_rows_from=[earlier, earlier], **cfg), log=quiet
        )
    (tmp_path / "old.json").write_text(json.dumps({"protocol": {"train_sizes": [1]}, "mean": [[[1.0]]]}))
    with pytest.raises(EvaluationError, match="not a transfer.json of this version"):
        evaluate_transfer(
            TransferConfig(sources=[str(tmp_path / "b")], add_rows_from=[str(tmp_path / "old.json")], **cfg), log=quiet
        )
    with pytest.raises(EvaluationError, match="does not exist"):
        evaluate_transfer(
            TransferConfig(sources=[str(tmp_path / "b")], add_rows_from=[str(tmp_path / "no.json")], **cfg), log=quiet
        )


def test_only_omegaconf_errors_are_reported_as_bad_configuration(monkeypatch, capsys):
    from omegaconf import OmegaConf
    from omegaconf.errors import InterpolationKeyError

    from boxpush.evaluation import entry

    cfg = OmegaConf.create({"sources": ["x"]})
    monkeypatch.setattr(
        entry.OmegaConf, "to_object", lambda c: (_ for _ in ()).throw(InterpolationKeyError("key 'k' not found"))
    )
    with pytest.raises(SystemExit) as info:
        entry.evaluate_from_hydra(cfg)
    assert info.value.code == 2 and "bad configuration: key 'k' not found" in capsys.readouterr().err
    # a bug while building the config is a bug: its traceback, not "bad configuration"
    monkeypatch.setattr(entry.OmegaConf, "to_object", lambda c: (_ for _ in ()).throw(AttributeError("a bug")))
    with pytest.raises(AttributeError, match="a bug"):
        entry.evaluate_from_hydra(cfg)


def test_teams_are_tested_on_the_task_named_and_a_pool_mixing_tasks_is_refused(tmp_path, monkeypatch):
    from boxpush.evaluation import transfer

    fake_run(tmp_path / "t", 2, [50.0, 60.0])  # an old file: the T
    fake_run(tmp_path / "l", 3, [50.0, 60.0], task="l")
    built = []

    class Recording(BoxPushEnv):
        def __init__(self, *args, task, **kwargs):
            built.append(task.name)
            super().__init__(*args, task=task, **kwargs)

    monkeypatch.setattr(transfer, "BoxPushEnv", Recording)
    cfg = dict(test_sizes=[2], noise=[0.0], episodes=4)
    own = evaluate_transfer(TransferConfig(sources=[str(tmp_path / "t")], **cfg), log=lambda *_: None)
    assert built == ["t"] and own["protocol"]["test_task"] == "t" and own["protocol"]["world"]["task"]["name"] == "t"
    other = evaluate_transfer(TransferConfig(sources=[str(tmp_path / "t")], test_task="l", **cfg), log=lambda *_: None)
    assert built[1:] == ["l"] and other["protocol"]["test_task"] == "l"
    assert other["protocol"]["world"] == own["protocol"]["world"]  # the world the teams were trained in
    back = evaluate_transfer(TransferConfig(sources=[str(tmp_path / "l")], test_task="t", **cfg), log=lambda *_: None)
    assert built[2:] == ["t"] and back["protocol"]["world"]["task"]["name"] == "l"
    with pytest.raises(EvaluationError, match="was trained in another world"):
        evaluate_transfer(
            TransferConfig(sources=[str(tmp_path / "t"), str(tmp_path / "l")], **cfg), log=lambda *_: None
        )
    with pytest.raises(ConfigError, match="test_task must be a task of conf/task/"):
        TransferConfig(sources=["x"], test_task="u")


def test_a_cell_of_the_published_fig5_matrix_recomputes_from_its_committed_networks():
    """docs/reproduction/paper_fig5/: the matrix's row 1 was evaluated from the published kept networks
    (networks/kept_networks_n1.pt), so evaluate.py recomputes its cell N_1^1 at noise 0 from that file alone,
    under the committed protocol (100 episodes, seed 0). On the machine that evaluated it the numbers agree
    exactly; another CPU may round the networks' float32 products differently, which can flip a near-tied
    greedy action and so change an episode's score, hence the tolerance of 3 points (3 of 100 episodes)."""
    folder = ROOT / "docs" / "reproduction" / "paper_fig5"
    committed = json.loads((folder / "transfer" / "transfer.json").read_text())
    p = committed["protocol"]
    published = folder / "networks" / "kept_networks_n1.pt"
    assert p["rows_from"]["1"] == "evaluated" and any("kept_networks_n1.pt" in s for s in committed["sources"])
    res = evaluate_transfer(
        TransferConfig(sources=[str(published)], test_sizes=[1], noise=[0.0], episodes=p["episodes"], seed=p["seed"]),
        log=lambda *_: None,
    )
    cell = committed["mean"][p["noise"].index(0.0)][p["train_sizes"].index(1)][p["test_sizes"].index(1)]
    assert res["protocol"]["top_k"] == {"1": p["top_k"]["1"]}
    assert abs(res["mean"][0, 0, 0].item() - cell) <= 3.0, (res["mean"][0, 0, 0].item(), cell)
