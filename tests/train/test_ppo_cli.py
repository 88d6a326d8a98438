"""``python -m train.ppo`` (the alias of ``python -m train ppo``) at its edges: bad input exits 2 with
one line on stderr and creates nothing; budgets that are not whole rollouts warn; saved models carry
their training metadata."""

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from stable_baselines3 import PPO

from policies.export import TRAINING_METADATA_ATTRIBUTE
from tests.cli import exit_2
from train.policy_io import metadata_path_for
from train.ppo import MODEL_NAME, SUMMARY_NAME, main

torch.set_num_threads(1)

REPO_ROOT = Path(__file__).resolve().parents[2]
PROG = "python -m train.ppo"
SHORT_EVAL = ["--eval-episodes", "1", "--eval-every", "0"]  # one held-out episode, of the final model only
TINY = ["--n-steps", "64", "--batch-size", "32", "--checkpoint-every", "0", "--verbose", "0", *SHORT_EVAL]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny run asked for 100 steps (trains 128: two rollouts of 64), checkpoints every 64."""
    out = tmp_path_factory.mktemp("ppo-cli") / "run"
    argv = ["--timesteps", "100", "--n-steps", "64", "--batch-size", "32", "--checkpoint-every", "64"]
    stderr, stdout = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(stdout):
        assert main([*argv, *SHORT_EVAL, "--seed", "1", "--out", str(out), "--verbose", "0"]) == 0
    return {"out": out, "stderr": stderr.getvalue(), "stdout": stdout.getvalue()}


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--timesteps", "0"], "--timesteps: must be an integer >= 1, got 0"),
        (["--timesteps", "-64"], "--timesteps: must be an integer >= 1, got -64"),
        (["--timesteps", "1e3"], "--timesteps: must be an integer >= 1, got '1e3'"),
        (["--timesteps", "63"], "less than one PPO rollout of 64 steps (--n-steps 64 x --n-envs 1)"),
        (["--timesteps", "100", "--n-steps", "1024"], "lower --n-steps or raise --timesteps"),
        (["--env", "Unknown/Env-v0"], "--env must be one of Panther/Backflip-v0, Panther/Balance-v0"),
        (["--backend", "mujoco"], "--backend: must be one of srb, pybullet, got 'mujoco'"),
        (["--seed", "-3"], "--seed: must be an integer in [0, 4294967295], got -3"),
        (["--seed", str(2**32)], "--seed: must be an integer in [0, 4294967295]"),
        (["--seed", str(2**32 - 1), "--n-envs", "2"], "seed 4294967295 + n_envs 2 - 1 exceeds"),
        (["--n-envs", "0"], "--n-envs: must be an integer >= 1, got 0"),
        (["--n-steps", "1"], "--n-steps: must be an integer >= 2, got 1"),
        (["--batch-size", "1"], "--batch-size: must be an integer >= 2, got 1"),
        (["--batch-size", "48"], "batch_size 48 must divide n_steps x n_envs = 64 x 1 = 64"),
        (["--learning-rate", "0"], "--learning-rate: must be a number in (0, 1], got 0"),
        (["--learning-rate=-1e-3"], "--learning-rate: must be a number in (0, 1]"),
        (["--learning-rate", "nan"], "--learning-rate: must be a number in (0, 1], got nan"),
        (["--learning-rate", "3"], "--learning-rate: must be a number in (0, 1], got 3"),
        (["--checkpoint-every", "-1"], "--checkpoint-every: must be an integer >= 0, got -1"),
        (["--log-std-init", "inf"], "--log-std-init: must be a number in [-10, 2], got inf"),
        (["--log-std-init", "5"], "--log-std-init: must be a number in [-10, 2], got 5"),
        (["--verbose", "2"], "--verbose: must be one of 0, 1, got '2'"),
        (["--buffer-size", "1000"], "buffer_size is a hyperparameter of sac, not of ppo"),
        (["--ent-coef", "auto"], "ent_coef 'auto' is SAC's learned coefficient; ppo takes a number"),
        (["--eval-episodes", "0"], "--eval-episodes: must be an integer >= 1, got 0"),
        (["--net-arch", "64,x"], "--net-arch: must be layer sizes >= 1 such as 64,64, got '64,x'"),
        (["--env-kwargs", "[1]"], "--env-kwargs: must be a JSON object, got '[1]'"),
        (["--env-kwargs", '{"speed": 3}'], "--env Panther/Trot-v0 --backend srb: "),
        (["--ray", "local", "--vec-env", "subproc"], "--ray runs the copies as Ray actors"),
        (["--resume", "missing.zip"], "--resume missing.zip does not exist"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_bad_option_exits_2_and_creates_nothing(extra, expected, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a relative --resume resolves here
    out = tmp_path / "run"
    line = exit_2(main, PROG, ["--timesteps", "128", *TINY, "--out", str(out), *extra], capsys)
    assert expected in line
    assert ".zip.zip" not in line
    assert sorted(os.listdir(tmp_path)) == []  # no run folder, nothing else


def test_missing_required_options_are_one_line(tmp_path, capsys):
    line = exit_2(main, PROG, ["--out", str(tmp_path / "run")], capsys)
    assert "--timesteps" in line and not (tmp_path / "run").exists()


def test_out_must_be_a_directory(tmp_path, capsys):
    existing = tmp_path / "notes.txt"
    existing.write_text("keep me\n")
    assert "is an existing file" in exit_2(
        main, PROG, ["--timesteps", "128", *TINY, "--out", str(existing)], capsys
    )
    line = exit_2(main, PROG, ["--timesteps", "128", *TINY, "--out", str(existing / "run")], capsys)
    assert "is a file, not a directory" in line
    assert "--out must not be empty" in exit_2(main, PROG, ["--timesteps", "128", *TINY, "--out", ""], capsys)
    assert existing.read_text() == "keep me\n" and sorted(os.listdir(tmp_path)) == ["notes.txt"]


def test_resume_refuses_foreign_files_and_other_envs(run, tmp_path, capsys):
    text = tmp_path / "model.zip"
    text.write_text("not a zip\n")
    out = tmp_path / "resumed"
    base = ["--timesteps", "256", *TINY, "--out", str(out)]
    line = exit_2(main, PROG, [*base, "--resume", str(text)], capsys)
    assert f"--resume {text} is not a stable-baselines3 PPO or SAC zip" in line
    model = str(run["out"] / MODEL_NAME)
    line = exit_2(main, PROG, [*base, "--resume", model, "--env", "Panther/Pose-v0"], capsys)
    assert line.endswith(f"--resume {model} was trained on Panther/Trot-v0, not Panther/Pose-v0")
    checkpoint = str(run["out"] / "checkpoints" / "ppo_64_steps.zip")
    line = exit_2(main, PROG, [*base, "--resume", checkpoint, "--env", "Panther/Pose-v0"], capsys)
    assert "was trained on Panther/Trot-v0" in line  # checkpoints carry the metadata too
    line = exit_2(main, PROG, ["--timesteps", "128", *TINY, "--out", str(out), "--resume", model], capsys)
    assert "--timesteps 128 is not above the 128 steps" in line
    line = exit_2(main, PROG, ["--timesteps", "150", *TINY, "--out", str(out), "--resume", model], capsys)
    assert "less than one PPO rollout of 64 steps (n_steps 64 of --resume" in line
    assert not out.exists()


def test_budget_not_a_multiple_of_the_rollout_warns_and_is_recorded(run):
    warning = [line for line in run["stderr"].splitlines() if line]
    assert warning == [
        f"{PROG}: warning: --timesteps 100 is not a multiple of the 64-step rollout "
        "(--n-steps 64 x --n-envs 1): 128 steps will be trained"
    ]
    summary = json.loads((run["out"] / SUMMARY_NAME).read_text())
    assert summary["timesteps"] == 128 and summary["timesteps_this_run"] == 128
    assert summary["timesteps_requested"] == 100 and summary["rollout_steps"] == 64
    assert json.loads(run["stdout"])["timesteps"] == 128
    assert "PPO" not in run["stderr"]  # no progress bar when stderr is not a terminal


def test_saved_models_carry_their_training_metadata(run):
    expected = {
        "format": 1,
        "env_id": "Panther/Trot-v0",
        "task": "trot",
        "backend": "srb",
        "action": "gait_footholds_body",
        "observation_shape": [68],
        "action_shape": [17],
        "algorithm": "ppo",
    }
    model_path = run["out"] / MODEL_NAME
    assert json.loads(metadata_path_for(model_path).read_text()) == expected
    assert metadata_path_for(model_path) == run["out"] / "model.meta.json"
    for path in (model_path, run["out"] / "checkpoints" / "ppo_64_steps.zip"):
        assert getattr(PPO.load(path, device="cpu"), TRAINING_METADATA_ATTRIBUTE) == expected
    assert json.loads((run["out"] / SUMMARY_NAME).read_text())["policy"] == expected


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_only_on_a_terminal(tmp_path, monkeypatch):
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(["--timesteps", "64", *TINY, "--out", str(tmp_path / "run")]) == 0
    assert "PPO" in terminal.getvalue() and "64/64" in terminal.getvalue()


def test_command_line_process_exits_2_with_one_line(tmp_path):
    out = tmp_path / "run"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "train.ppo",
            "--env",
            "Unknown/Env-v0",
            "--timesteps",
            "64",
            "--out",
            str(out),
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.splitlines() == [
        f"{PROG}: error: --env must be one of Panther/Backflip-v0, Panther/Balance-v0, Panther/Bound-v0, "
        "Panther/Pose-v0, "
        "Panther/Trot-v0, got 'Unknown/Env-v0'"
    ]
    assert result.stdout == "" and not out.exists()
