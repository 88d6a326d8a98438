"""``python -m policies.export`` at its edges: bad input exits 2 with one line on stderr, writes nothing."""

import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import VecNormalize

from policies.export import TRAINING_METADATA_ATTRIBUTE, load_policy, main
from tests.cli import exit_2
from train.ppo import PPOConfig, build_model, make_vec_env

torch.set_num_threads(1)

REPO_ROOT = Path(__file__).resolve().parents[2]
PROG = "python -m policies.export"
CONFIG = PPOConfig(env_id="Panther/Trot-v0", backend="srb", n_steps=64, batch_size=32, seed=3)
TRAINED_ON = {"format": 1, "env_id": "Panther/Trot-v0", "action": "gait_footholds_body"}


@pytest.fixture(scope="module")
def venv():
    env = make_vec_env(CONFIG, monitor_dir=None)
    yield env
    env.close()


@pytest.fixture(scope="module")
def model_path(venv, tmp_path_factory):
    """An untrained PPO saved with training metadata, in a folder of its own."""
    model = build_model(CONFIG, venv)
    setattr(model, TRAINING_METADATA_ATTRIBUTE, TRAINED_ON)
    path = tmp_path_factory.mktemp("export-cli") / "model.zip"
    model.save(path)
    return path


def test_missing_or_foreign_model(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = ["--out", "sub/policy.pt"]
    assert exit_2(main, PROG, ["--model", "missing.zip", *out], capsys).endswith(
        "--model missing.zip does not exist"
    )
    Path("notes.zip").write_text("not a zip\n")
    line = exit_2(main, PROG, ["--model", "notes.zip", *out], capsys)
    assert line.endswith("--model notes.zip is not a stable-baselines3 PPO or SAC zip (not a zip file)")
    with zipfile.ZipFile("other.zip", "w") as archive:
        archive.writestr("readme.txt", "hello")
    assert "no 'data' and 'policy.pth'" in exit_2(main, PROG, ["--model", "other.zip", *out], capsys)
    assert sorted(os.listdir(tmp_path)) == ["notes.zip", "other.zip"]  # no sub/, no policy.pt


def test_bad_out(model_path, tmp_path, capsys):
    model = ["--model", str(model_path)]
    assert "is a directory; give a file path" in exit_2(main, PROG, [*model, "--out", str(tmp_path)], capsys)
    (tmp_path / "file").write_text("x")
    line = exit_2(main, PROG, [*model, "--out", str(tmp_path / "file" / "policy.pt")], capsys)
    assert "is a file, not a directory" in line
    assert "is the --model file" in exit_2(main, PROG, [*model, "--out", str(model_path)], capsys)
    assert "--out must not be empty" in exit_2(main, PROG, [*model, "--out", ""], capsys)
    assert sorted(os.listdir(tmp_path)) == ["file"] and zipfile.is_zipfile(model_path)


def test_bad_vecnormalize(model_path, venv, tmp_path, capsys):
    base = ["--model", str(model_path), "--out", str(tmp_path / "new" / "policy.pt")]
    line = exit_2(main, PROG, [*base, "--vecnormalize", str(tmp_path / "nope.pkl")], capsys)
    assert line.endswith(f"--vecnormalize {tmp_path / 'nope.pkl'} does not exist")
    garbage = tmp_path / "garbage.pkl"
    garbage.write_bytes(pickle.dumps({"not": "a VecNormalize"}))
    assert "is not readable VecNormalize statistics" in exit_2(
        main, PROG, [*base, "--vecnormalize", str(garbage)], capsys
    )
    wrong = VecNormalize(venv, norm_obs=True, norm_reward=False)
    wrong.obs_rms.mean, wrong.obs_rms.var = np.zeros(10), np.ones(10)
    wrong.save(str(tmp_path / "wrong.pkl"))
    line = exit_2(main, PROG, [*base, "--vecnormalize", str(tmp_path / "wrong.pkl")], capsys)
    assert "shape (10,), the model needs (68,)" in line
    assert not (tmp_path / "new").exists()


def test_export_writes_the_training_metadata_and_no_partial_file(model_path, tmp_path, capsys):
    out = tmp_path / "a" / "b" / "policy.pt"
    assert main(["--model", str(model_path)[: -len(".zip")], "--out", str(out)]) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    assert os.listdir(out.parent) == ["policy.pt"]
    _, metadata = load_policy(out)
    assert metadata["training"] == TRAINED_ON and metadata["observation_size"] == 68


def test_command_line_process_exits_2_with_one_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "policies.export", "--model", "missing.zip", "--out", str(tmp_path / "p.pt")],
        cwd=tmp_path,
        env={
            **os.environ,
            "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])),
        },
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.splitlines() == [f"{PROG}: error: --model missing.zip does not exist"]
    assert os.listdir(tmp_path) == []
