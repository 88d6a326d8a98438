"""``python -m train ALGO --conditions TASK``: training on a benchmark's draws, evaluated on held-out
draws, the policy then benchmarked on its own action space; careless combinations refused."""

from __future__ import annotations

import json

import pytest

from train.benchmark import main as benchmark
from train.cli import main


def test_a_run_on_the_disturbance_draws_trains_evaluates_and_benchmarks(tmp_path):
    out = tmp_path / "run"
    argv = ["ppo", "--env", "Panther/Trot-v0", "--conditions", "disturbances", "--env-kwargs",
            '{"action": "residual"}', "--timesteps", "256", "--n-steps", "128", "--batch-size", "64",
            "--seed", "1", "--eval-episodes", "1", "--checkpoint-every", "0", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["conditions"] == "disturbances" and config["env_kwargs"] == {"action": "residual"}
    meta = json.loads((out / "model.meta.json").read_text())
    assert meta["env_id"] == "Panther/Trot-v0" and meta["action"] == "residual"
    assert meta["action_shape"] == [24]
    bench = ["disturbances", "--policy", str(out / "model.zip"), "--episodes", "1", "--seed", "5",
             "--backend", "srb", "--seconds", "0.5", "--workers", "1"]  # fmt: skip
    bench += ["--out", str(tmp_path / "b")]
    metrics = benchmark(bench)
    assert metrics["episodes"] == 1 and len(metrics["per_episode"]) == 1


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--env", "Panther/Backflip-v0"], "runs on Panther/Trot-v0"),
        (["--env-kwargs", '{"command": [1, 0, 0]}'], "may set only action"),
        (["--seed", "9999", "--n-envs", "2"], "benchmark seed 10000"),
        (["--seed", "9998", "--eval-episodes", "3"], "benchmark seed 1010000"),
    ],
)
def test_careless_combinations_exit_2_with_one_line(extra, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        out = str(tmp_path / "x")
        main(["ppo", "--conditions", "disturbances", "--timesteps", "2048", "--out", out, *extra])
    assert error.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "x").exists()
