"""``python -m train ALGO``: a tiny PPO and a tiny SAC run write the whole run folder (config,
provenance, statistics, TensorBoard, checkpoints, model, held-out evaluation curve, summary);
``--resume`` continues both; config files sit between the defaults and the command line; bad input
exits 2 with one line and creates nothing."""

from __future__ import annotations

import contextlib
import io
import json
import os
import pickle
import shutil
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

from policies.export import TRAINING_METADATA_ATTRIBUTE, load_sb3_model
from tests.cli import exit_2
from tests.train.test_ppo_cli import _Terminal
from train import run as run_module
from train.cli import build_parser, check_args, main
from train.config import FIELDS, TrainConfig, field_docs, load_config_file
from train.heldout import EVAL_COLUMNS, eval_seeds, model_actor, read_rows, run_episodes
from train.run import MODEL_NAME, SUMMARY_NAME, train

torch.set_num_threads(1)

REPO_ROOT = Path(__file__).resolve().parents[2]
PROG = "python -m train"
SHORT_EPISODES = ["--env-kwargs", '{"max_episode_steps": 40}']  # 40-decision episodes: fast evaluations
TINY = {  # per algorithm: the budget, and checkpoints and held-out evaluations at each third of it
    "ppo": ["--timesteps", "96", "--n-steps", "32", "--batch-size", "32", "--checkpoint-every", "32"],
    "sac": ["--timesteps", "90", "--learning-starts", "30", "--buffer-size", "500", "--batch-size", "64",
            "--checkpoint-every", "30"],
}  # fmt: skip
EVERY = {"ppo": 32, "sac": 30}
SEED = 3


def tiny_argv(algo: str, out: Path, *extra: str) -> list[str]:
    evaluations = ["--eval-every", str(EVERY[algo]), "--eval-episodes", "2", *SHORT_EPISODES]
    return [algo, *TINY[algo], *evaluations, "--seed", str(SEED), "--out", str(out), *extra]


def run_quietly(argv: list[str]) -> dict[str, str]:
    stderr, stdout = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(stdout):
        assert main(argv) == 0
    return {"stderr": stderr.getvalue(), "stdout": stdout.getvalue()}


@pytest.fixture(scope="module", params=["ppo", "sac"])
def tiny_run(request, tmp_path_factory):
    """A tiny run of each algorithm: three checkpoints and three held-out evaluations."""
    algo = request.param
    out = tmp_path_factory.mktemp(f"train-{algo}") / "run"
    printed = run_quietly(tiny_argv(algo, out))
    return {"algo": algo, "out": out, **printed}


# --- the run folder -------------------------------------------------------------------------------
def test_the_run_folder_holds_every_file(tiny_run):
    out, algo = tiny_run["out"], tiny_run["algo"]
    names = {"config.json", "run_info.json", "vecnormalize.pkl", "tb", "checkpoints", "model.zip"}
    names |= {"model.meta.json", "train_summary.json", "eval.csv", "eval.png", "monitor", "progress.csv"}
    if algo == "sac":
        names.add("replay_buffer.pkl")
    assert set(os.listdir(out)) == names
    steps = [EVERY[algo] * k for k in (1, 2, 3)]
    expected = {f"{algo}_{n}_steps.zip" for n in steps} | {
        f"{algo}_vecnormalize_{n}_steps.pkl" for n in steps
    }
    if algo == "sac":
        expected |= {f"sac_replay_buffer_{n}_steps.pkl" for n in steps}
    assert set(os.listdir(out / "checkpoints")) == expected
    assert (out / "eval.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (
        out / "eval.png"
    ).stat().st_size > 10_000
    assert tiny_run["stderr"] == ""  # whole rollouts, no terminal: no warning, no bar
    printed = json.loads(tiny_run["stdout"].splitlines()[-1])
    assert printed["timesteps"] == steps[-1] and 0.0 <= printed["eval_fall_fraction"] <= 1.0


def test_config_json_is_the_resolved_config_and_reads_back(tiny_run):
    out, algo = tiny_run["out"], tiny_run["algo"]
    config = json.loads((out / "config.json").read_text())
    assert list(config) == list(FIELDS)  # every field, resolved
    assert config["algo"] == algo and config["seed"] == SEED and config["eval_every"] == EVERY[algo]
    assert config["env_kwargs"] == {"max_episode_steps": 40} and config["gamma"] == 0.99
    if algo == "ppo":
        assert config["n_steps"] == 32 and config["n_epochs"] == 10 and config["normalize_reward"] is True
        assert config["buffer_size"] is None and config["learning_starts"] is None
    else:
        assert config["buffer_size"] == 500 and config["ent_coef"] == "auto_0.1" and config["tau"] == 0.005
        assert config["normalize_reward"] is False and config["n_steps"] is None
    reread = TrainConfig(**load_config_file(out / "config.json"))
    assert json.loads(json.dumps(run_module.jsonable(reread.__dict__))) == config


def test_run_info_records_revision_versions_command_and_start(tiny_run):
    info = json.loads((tiny_run["out"] / "run_info.json").read_text())
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True)
    assert info["git"]["revision"] == head.stdout.strip() and isinstance(info["git"]["dirty"], bool)
    versions = info["versions"]
    assert versions["torch"] == torch.__version__ and versions["numpy"] == np.__version__
    assert {"python", "stable-baselines3", "gymnasium", "pybullet", "proxsuite"} <= set(versions)
    assert info["command"].startswith(f"python -m train {tiny_run['algo']} --timesteps ")
    assert datetime.fromisoformat(info["started"]).tzinfo is not None


def test_outside_a_checkout_the_revision_is_null(tmp_path):
    assert run_module.git_revision(tmp_path) is None


def test_statistics_checkpoints_and_model_carry_the_algorithm(tiny_run):
    out, algo = tiny_run["out"], tiny_run["algo"]
    with open(out / "vecnormalize.pkl", "rb") as f:
        statistics = pickle.load(f)
    assert statistics.norm_reward is (algo == "ppo") and statistics.norm_obs is False
    metadata = json.loads((out / "model.meta.json").read_text())
    assert metadata["algorithm"] == algo and metadata["env_id"] == "Panther/Trot-v0"
    for path in (out / MODEL_NAME, out / "checkpoints" / f"{algo}_{EVERY[algo]}_steps.zip"):
        model = load_sb3_model(path)
        assert type(model).__name__ == algo.upper()
        assert getattr(model, TRAINING_METADATA_ATTRIBUTE) == metadata


def test_tensorboard_logs_the_losses_and_the_evaluations(tiny_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tiny_run["out"] / "tb"))
    events.Reload()
    scalars = set(events.Tags()["scalars"])
    assert {"eval/mean_return", "eval/fall_fraction", "time/total_timesteps"} <= scalars
    assert any(tag.startswith("train/") for tag in scalars)
    assert events.Scalars("time/total_timesteps")[-1].value == 3 * EVERY[tiny_run["algo"]]


def test_eval_csv_is_the_curve_on_held_out_seeds(tiny_run):
    out, algo = tiny_run["out"], tiny_run["algo"]
    rows = read_rows(out / "eval.csv")
    assert list(rows[0]) == list(EVAL_COLUMNS)
    assert [row["timesteps"] for row in rows] == [EVERY[algo] * k for k in (1, 2, 3)]
    for row in rows:
        assert 0 < row["mean_length"] <= 40 and 0.0 <= row["fall_fraction"] <= 1.0 and row["std_return"] >= 0
    summary = json.loads((out / SUMMARY_NAME).read_text())
    seeds = summary["eval"]["seeds"]
    assert seeds == eval_seeds(SEED, 2) == [1_000_003, 1_000_004]
    assert summary["eval"]["training_seeds"] == [SEED] and not set(seeds) & {SEED}
    assert summary["eval"]["final"] == rows[-1]
    # the final row is the saved model's deterministic episodes on exactly those seeds
    env = gymnasium.make("Panther/Trot-v0", backend="srb", max_episode_steps=40)
    episodes = run_episodes(env, model_actor(load_sb3_model(out / MODEL_NAME)), seeds)
    env.close()
    assert np.mean([e.total for e in episodes]) == pytest.approx(rows[-1]["mean_return"], abs=1e-9)
    assert np.mean([e.fell for e in episodes]) == rows[-1]["fall_fraction"]


def test_train_summary(tiny_run):
    summary = json.loads((tiny_run["out"] / SUMMARY_NAME).read_text())
    steps = 3 * EVERY[tiny_run["algo"]]
    assert (
        summary["algo"] == tiny_run["algo"] and summary["timesteps"] == summary["timesteps_this_run"] == steps
    )
    assert summary["rollout_steps"] == (32 if tiny_run["algo"] == "ppo" else 1)
    assert summary["eval_time_s"] > 0 and summary["run_time_s"] > summary["wall_time_s"] > 0
    assert summary["episodes"] >= 1 and summary["mean_length_last"] <= 40
    assert summary["config"] == json.loads((tiny_run["out"] / "config.json").read_text())


# --- resume ---------------------------------------------------------------------------------------
def test_resume_continues_the_steps_the_curve_and_the_replay_buffer(tiny_run, tmp_path):
    algo, every = tiny_run["algo"], EVERY[tiny_run["algo"]]
    out = tmp_path / "run"
    shutil.copytree(tiny_run["out"], out)
    checkpoint = out / "checkpoints" / f"{algo}_{2 * every}_steps.zip"
    argv = tiny_argv(algo, out, "--resume", str(checkpoint), "--gamma", "0.9")
    argv[argv.index("--timesteps") + 1] = str(4 * every)
    printed = run_quietly(argv)
    assert printed["stderr"].splitlines() == [
        f"{PROG}: warning: --resume {checkpoint} trains with its own hyperparameters: "
        "--gamma 0.9 is ignored (the model's: 0.99)"
    ]
    summary = json.loads((out / SUMMARY_NAME).read_text())
    assert summary["timesteps"] == 4 * every and summary["timesteps_this_run"] == 2 * every
    assert summary["config"]["resume"] == str(checkpoint) and summary["config"]["gamma"] == 0.99
    rows = read_rows(out / "eval.csv")  # the earlier rows kept, the resumed run's appended
    assert [row["timesteps"] for row in rows] == [every, 2 * every, 3 * every, 3 * every, 4 * every]
    assert {"config_until_60.json", "run_info_until_60.json", "progress_until_60.csv"} <= set(
        os.listdir(out)
    ) or (algo == "ppo" and {"config_until_64.json", "progress_until_64.csv"} <= set(os.listdir(out)))
    if algo == "sac":  # the checkpoint's 60 transitions and the 60 collected since
        with open(out / "replay_buffer.pkl", "rb") as f:
            buffer = pickle.load(f)
        assert buffer.size() == 4 * every and not buffer.full
        with open(out / "checkpoints" / f"sac_replay_buffer_{2 * every}_steps.pkl", "rb") as f:
            assert pickle.load(f).size() == 2 * every


def test_resume_refuses_the_other_algorithm(tiny_run, tmp_path, capsys):
    algo = tiny_run["algo"]
    other = "sac" if algo == "ppo" else "ppo"
    model = str(tiny_run["out"] / MODEL_NAME)
    argv = [other, "--timesteps", "500", "--out", str(tmp_path / "x"), "--resume", model]
    line = exit_2(main, PROG, argv, capsys)
    assert line.endswith(f"--resume {model} holds a {algo} model, not a {other} one")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("tiny_run", ["sac"], indirect=True)  # PPO has no replay buffer
def test_sac_resume_without_its_replay_buffer_warns(tiny_run, tmp_path):
    shutil.copy(tiny_run["out"] / MODEL_NAME, tmp_path / MODEL_NAME)
    argv = tiny_argv("sac", tmp_path / "run", "--resume", str(tmp_path / MODEL_NAME))
    argv[argv.index("--timesteps") + 1] = "91"
    parsed = build_parser().parse_args(argv)
    config, notes = check_args(parsed)
    assert notes == [
        f"--resume {tmp_path / MODEL_NAME}: no replay buffer {tmp_path / 'replay_buffer.pkl'} beside it; "
        "sac continues with an empty one"
    ]
    assert config.buffer_size == 500 and not (tmp_path / "run").exists()


# --- config files ---------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", ["toml", "json"])
def test_the_command_line_overrides_the_config_file_which_overrides_the_defaults(suffix, tmp_path):
    values = {"learning_rate": 1e-3, "n_steps": 32, "batch_size": 32, "total_timesteps": 64, "seed": 7}
    values |= {"out_dir": str(tmp_path / "from-file"), "net_arch": [32, 16], "normalize_reward": False}
    path = tmp_path / f"run.{suffix}"
    if suffix == "json":
        path.write_text(json.dumps(values))
    else:
        path.write_text("\n".join(f"{k} = {json.dumps(v).lower()}" for k, v in values.items()) + "\n")
    argv = ["ppo", "--config", str(path), "--learning-rate", "5e-4", "--out", str(tmp_path / "cli")]
    config, notes = check_args(build_parser().parse_args([*argv, "--normalize-reward"]))
    assert config.learning_rate == 5e-4 and config.out_dir == str(tmp_path / "cli")  # the command line
    assert config.n_steps == 32 and config.seed == 7 and config.net_arch == (32, 16)  # the file
    assert config.normalize_reward is True  # --normalize-reward over the file's false
    assert config.n_epochs == 10 and config.gamma == 0.99 and config.eval_every == 6  # the defaults
    assert notes == [] and not (tmp_path / "cli").exists()
    config, _ = check_args(build_parser().parse_args(["ppo", "--config", str(path)]))
    assert config.total_timesteps == 64 and config.normalize_reward is False and config.learning_rate == 1e-3


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (
            '{"lerning_rate": 1e-3}',
            "unknown key 'lerning_rate', not a TrainConfig field; did you mean 'learning_rate'?",
        ),
        ('{"zzz": 1}', "unknown key 'zzz', not a TrainConfig field (see docs/training.md)"),
        ('{"batch_size": 1}', "batch_size: must be an integer >= 2, got 1"),
        ('{"n_steps": 64.5}', "n_steps: must be an integer >= 2, got '64.5'"),
        ('{"n_steps": true}', "n_steps: must be an integer >= 2, got 'true'"),
        ('{"learning_rate": "fast"}', "learning_rate: must be a number in (0, 1], got 'fast'"),
        ('{"normalize_obs": 1}', "normalize_obs: must be true or false, got '1'"),
        ('{"net_arch": [64, 0]}', "net_arch: must be layer sizes >= 1 such as 64,64, got '64,0'"),
        ('{"backend": "mujoco"}', "backend: must be one of srb, pybullet, got 'mujoco'"),
        ('{"env_id": 3}', "env_id: must be a string, got 3"),
        ("[1, 2]", "must hold an object of TrainConfig fields, not list"),
        (
            "{not json",
            "is not valid JSON (Expecting property name enclosed in double quotes: line 1 column 2 (char 1))",
        ),
    ],
)
def test_bad_config_files_exit_2_naming_the_key(content, expected, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(content)
    argv = ["ppo", "--config", str(path), "--timesteps", "64", "--out", str(tmp_path / "run")]
    line = exit_2(main, PROG, argv, capsys)
    assert line.startswith(f"{PROG}: error: --config {path}") and line.endswith(expected)
    assert sorted(os.listdir(tmp_path)) == ["bad.json"]


def test_config_file_edges(tmp_path, capsys):
    base = ["sac", "--timesteps", "64", "--out", str(tmp_path / "run")]
    line = exit_2(main, PROG, [*base, "--config", str(tmp_path / "missing.toml")], capsys)
    assert line.endswith(f"--config {tmp_path / 'missing.toml'} does not exist")
    (tmp_path / "c.yaml").write_text("a: 1\n")
    line = exit_2(main, PROG, [*base, "--config", str(tmp_path / "c.yaml")], capsys)
    assert line.endswith("a config file ends in .json or .toml")
    (tmp_path / "c.toml").write_text("n_steps = 64\n")  # PPO's, given to SAC
    line = exit_2(main, PROG, [*base, "--config", str(tmp_path / "c.toml")], capsys)
    assert line.endswith("n_steps is a hyperparameter of ppo, not of sac")
    (tmp_path / "d.toml").write_text("n_steps = [\n")
    assert "is not valid TOML" in exit_2(main, PROG, [*base, "--config", str(tmp_path / "d.toml")], capsys)
    assert not (tmp_path / "run").exists()


def test_every_field_is_documented_and_has_an_option():
    docs = field_docs()
    assert set(docs) == set(FIELDS) and all(len(doc) > 20 for doc in docs.values())
    help_text = build_parser().format_help()
    for option in ("--timesteps", "--out", "--env", "--ray", "--learning-starts", "--no-normalize-reward"):
        assert option in help_text
    training_md = (REPO_ROOT / "docs" / "training.md").read_text()
    assert all(f"`{name}`" in training_md for name in FIELDS)


# --- bad input ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["td3", "--timesteps", "64"], "argument ALGO: invalid choice: 'td3'"),
        (
            ["sac", "--out", "x"],
            "--timesteps is required (on the command line, or total_timesteps in --config)",
        ),
        (["sac", "--timesteps", "64", "--n-steps", "64"], "n_steps is a hyperparameter of ppo, not of sac"),
        (["sac", "--timesteps", "64", "--buffer-size", "100"], "batch_size 256 exceeds buffer_size 100"),
        (
            ["sac", "--timesteps", "64", "--ent-coef", "auto_x"],
            "--ent-coef: must be a number >= 0, auto or auto_",
        ),
        (["sac", "--timesteps", "64", "--tau", "0"], "--tau: must be a number in (0, 1], got 0"),
        (
            ["sac", "--timesteps", "1", "--n-envs", "2"],
            "less than one SAC rollout of 2 steps (--train-freq 1 x --n-envs 2)",
        ),
        (["ppo", "--timesteps", "64", "--gamma", "1.5"], "--gamma: must be a number in (0, 1], got 1.5"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_bad_input_exits_2_and_creates_nothing(argv, expected, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = [] if "--out" in argv else ["--out", str(tmp_path / "run")]
    line = exit_2(main, PROG, [*argv, *out], capsys)
    assert expected in line
    assert os.listdir(tmp_path) == []


def test_sac_budget_warnings(tmp_path):
    argv = [
        "sac",
        "--timesteps",
        "101",
        "--n-envs",
        "2",
        "--learning-starts",
        "500",
        "--out",
        str(tmp_path / "r"),
    ]
    _, notes = check_args(build_parser().parse_args(argv))
    assert notes == [
        "--timesteps 101 is not a multiple of the 2-step rollout (--train-freq 1 x --n-envs 2): "
        "102 steps will be trained",
        "learning_starts 500 is not below the 102 steps trained: no gradient step will be taken",
    ]


def test_command_line_process_exits_2_with_one_line(tmp_path):
    argv = [sys.executable, "-m", "train", "sac", "--timesteps", "64", "--learning-rate", "2", "--out", "r"]
    result = subprocess.run(argv, cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    expected = f"{PROG}: error: argument --learning-rate: must be a number in (0, 1], got 2"
    assert result.stderr.splitlines() == [expected]
    assert result.stdout == "" and not (REPO_ROOT / "r").exists()


# --- progress bar and optional TensorBoard --------------------------------------------------------
def test_progress_bar_on_a_terminal_names_the_algorithm(tmp_path, monkeypatch):
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    argv = [
        "sac",
        "--timesteps",
        "20",
        "--learning-starts",
        "10",
        "--buffer-size",
        "100",
        "--batch-size",
        "8",
    ]
    argv += ["--eval-every", "0", "--eval-episodes", "1", *SHORT_EPISODES, "--checkpoint-every", "0"]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main([*argv, "--out", str(tmp_path / "run")]) == 0
    assert "SAC" in terminal.getvalue() and "20/20" in terminal.getvalue()


def test_without_tensorboard_one_warning_and_no_tb_folder(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # import fails as if not installed
    run_module.tensorboard_available.cache_clear()
    config = TrainConfig(
        total_timesteps=32, n_steps=32, batch_size=32, out_dir=str(tmp_path / "a"), eval_episodes=1,
        env_kwargs={"max_episode_steps": 20}, checkpoint_every=0,
    )  # fmt: skip
    try:
        with pytest.warns(UserWarning, match="tensorboard is not installed") as warned:
            train(config)
            assert run_module.tensorboard_available() is False
    finally:
        run_module.tensorboard_available.cache_clear()
    ours = [w for w in warned if issubclass(w.category, UserWarning) and "tensorboard" in str(w.message)]
    assert len(ours) == 1, [f"{w.category.__name__}: {w.message}" for w in warned]
    assert not (tmp_path / "a" / "tb").exists() and (tmp_path / "a" / "progress.csv").exists()
