"""``python -m train.evaluate --env Panther/Backflip-v0``: the baseline's flip on both backends, its
outputs, and the options that do not belong to the flip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from train.evaluate import evaluate, main

FLIP = "Panther/Backflip-v0"
PNG = b"\x89PNG\r\n\x1a\n"


def flip(out, *extra: str) -> dict:
    return evaluate(["--env", FLIP, "--policy", "baseline", "--seed", "0", "--out", str(out), *extra])


@pytest.fixture(scope="module")
def pybullet_flip(tmp_path_factory):
    out = tmp_path_factory.mktemp("flip-pybullet")
    return flip(out), out


def test_the_baseline_lands_the_flip_on_pybullet(pybullet_flip):
    metrics, _ = pybullet_flip
    assert metrics["landed"] is True and metrics["body_contact"] is False
    assert metrics["min_kappa_inv"] < 0.1  # it passes upright (measured 0.0062)
    assert metrics["landing_attitude_error_rad"] < 0.15  # measured 0.042; tolerance 0.3
    assert metrics["logR_y_monotonic"] is True and metrics["pitch_monotonic"] is False
    assert metrics["qp_failures"] == 0
    assert metrics["env"] == FLIP and metrics["backend"] == "pybullet" and metrics["policy"] == "baseline"
    assert metrics["stage_mm"] == 80.0 and metrics["state_source"] == "estimator"
    assert metrics["reward_terms"]["landed"] == pytest.approx(10.0)
    assert metrics["episode_return"] == pytest.approx(sum(metrics["reward_terms"].values()))
    # the episode ends by itself: 0.5 s hold + 0.656 s flip + 0.8 s (measured 1.956 s, 49 decisions)
    assert metrics["seconds_simulated"] == pytest.approx(1.956, abs=0.05)


def test_the_pybullet_flip_writes_metrics_plot_and_trace(pybullet_flip):
    metrics, out = pybullet_flip
    assert json.loads((out / "metrics.json").read_text()) == metrics
    assert (out / "backflip.png").read_bytes()[:8] == PNG
    trace = np.load(out / "trace.npz")
    steps = len(trace["t"])
    assert steps == pytest.approx(1000 * metrics["seconds_simulated"], abs=2)  # one row per 1 ms step
    assert trace["R"].shape == (steps, 3, 3) and trace["q"].shape == (steps, 12)
    assert trace["feet_down"].shape == (steps, 4) and not trace["body_contact"].any()
    assert trace["t"][0] < 0.0 < trace["t"][-1]  # the hold, then the flip on the plan's clock
    assert not (out / "velocity.png").exists() and not (out / "video.mp4").exists()


def test_the_baseline_lands_the_flip_on_srb(tmp_path):
    metrics = flip(tmp_path, "--backend", "srb")
    assert metrics["landed"] is True and metrics["backend"] == "srb"
    assert metrics["landing_attitude_error_rad"] < 0.15  # measured 0.034 at the touchdown
    assert metrics["state_source"] == "ground_truth"
    assert json.loads((tmp_path / "metrics.json").read_text()) == metrics
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]  # no multibody log to plot


def test_seconds_cut_the_flip_short_and_say_so(tmp_path):
    metrics = evaluate(["--env", FLIP, "--backend", "srb", "--seconds", "0.3", "--out", str(tmp_path)])
    assert metrics["completed"] is False and "landed" not in metrics and metrics["seconds_simulated"] < 0.35


def test_main_returns_exit_status_0(tmp_path):
    assert main(["--env", FLIP, "--backend", "srb", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "metrics.json").exists()


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--env", FLIP, "--push-N", "5"], f"{FLIP} takes no --push-N"),
        (["--env", FLIP, "--push-N", "5", "--push-at", "1"], "takes no --push-N, --push-at"),
        (["--env", FLIP, "--command", "0", "0", "0"], f"{FLIP} takes no --command"),
        (["--env", FLIP, "--contact-detection", "observer"], "takes no --contact-detection"),
        (["--env", FLIP, "--stage-mm", "500"], "stage_mm must be in [20, 200], got 500"),
        (["--env", FLIP, "--stage-mm", "10"], "stage_mm must be in [20, 200], got 10"),
        (["--env", FLIP, "--mass-scale", "9"], "mass_scale"),
        (["--env", "Panther/Trot-v0"], "--seconds is required for Panther/Trot-v0"),
        (
            ["--env", "Panther/Trot-v0", "--seconds", "1", "--stage-mm", "80"],
            f"--stage-mm applies only to {FLIP}",
        ),
    ],
)
def test_options_that_do_not_fit_the_task_exit_2_and_write_nothing(argv, fragment, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_info:
        evaluate([*argv, "--backend", "srb", "--out", str(out)])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "Traceback" not in captured.err
    errors = [line for line in captured.err.splitlines() if "error:" in line]
    assert len(errors) == 1, captured.err
    assert errors[0].startswith("python -m train.evaluate: error: ") and fragment in errors[0], errors[0]
    assert captured.err.startswith("usage: python -m train.evaluate")  # argparse's usage, then the error
    assert not out.exists() and list(tmp_path.iterdir()) == []
