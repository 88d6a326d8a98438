"""The backflip on the multibody robot in PyBullet (``python -m experiments backflip``): RF-MPC lands
upside down after passing the upright pose, EA-MPC does not land; bad options are refused."""

from __future__ import annotations

import json
import math

import pytest

from experiments import backflip

TRIAL_KEYS = (
    "landed", "min_kappa_inv", "max_eR_stance_rad", "max_ep_stance_m", "logR_y_monotonic",
    "pitch_monotonic", "peak_knee_torque_Nm", "qp_failures", "mean_mpc_solve_ms",
)  # fmt: skip


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("backflip")
    return backflip.main(["--trials", "2", "--seed", "0", "--out", str(out)]), out


def test_rf_mpc_lands_every_trial_through_the_singular_pose(study):
    metrics, _ = study
    assert metrics["success_rate"] == 1.0
    assert metrics["median_min_kappa_inv"] < 0.1  # measured 0.0035 (trials 0.0062, 0.0007)
    assert len(metrics["trials"]) == 2
    for trial in metrics["trials"]:
        assert trial["landed"] is True
        assert trial["body_contact"] is False and trial["qp_failures"] == 0
        assert trial["landing_attitude_error_rad"] < 0.15  # measured 0.042, 0.073; tolerance 0.3
        assert trial["max_eR_stance_rad"] < 0.15  # measured 0.081, 0.092
        assert trial["max_ep_stance_m"] < 0.08  # measured 0.042, 0.055
        assert trial["logR_y_monotonic"] is True and trial["pitch_monotonic"] is False  # Fig. 17 (c)
        # measured 9.6, 9.8 N m; the actuators' limit is 12 N m
        assert 5.0 < trial["peak_knee_torque_Nm"] <= backflip.flip_config().actuators.max_torque_Nm
        assert 0.0 < trial["mean_mpc_solve_ms"] < 50.0  # measured 0.74-0.76 ms
    assert metrics["qp_failures"] == 0 and metrics["body_contacts"] == 0


def test_the_study_writes_its_promised_metrics_and_plot(study):
    metrics, out = study
    for key in ("success_rate", "trials", "median_min_kappa_inv"):
        assert key in metrics
    for trial in metrics["trials"]:
        missing = [key for key in TRIAL_KEYS if key not in trial]
        assert not missing, missing
        assert all(math.isfinite(trial[key]) for key in TRIAL_KEYS if isinstance(trial[key], float))
    written = json.loads((out / "metrics.json").read_text())
    assert written["success_rate"] == metrics["success_rate"]
    assert [t["landed"] for t in written["trials"]] == [t["landed"] for t in metrics["trials"]]
    assert written["stage_mm"] == 80.0 and written["plan_stage_mm"] == 80.0
    assert written["controller"] == "rfmpc"
    assert (out / "backflip.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (out / "backflip.mp4").exists()  # only with --video


def test_ea_mpc_does_not_land(tmp_path):
    # measured with --seed 0: 0 of 10 trials land (attitude 0.16-3.1 rad off, joints 0.03-0.08 rad
    # past their range); this trial lands 0.90 rad off the planned attitude.
    metrics = backflip.main(["--controller", "eampc", "--trials", "1", "--seed", "0", "--out", str(tmp_path)])
    trial = metrics["trials"][0]
    assert metrics["success_rate"] == 0.0 and trial["landed"] is False
    assert metrics["controller"] == "eampc"
    assert trial["min_kappa_inv"] > 0.1  # it stops short of upright (measured 0.134)
    assert trial["max_eR_stance_rad"] > 0.2  # measured 0.36 (RF-MPC: 0.08-0.09)
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "backflip.png").exists()


@pytest.mark.parametrize(
    ("bad", "fragment"),
    [
        (["--stage-mm", "500"], "--stage-mm"),
        (["--plan-stage-mm", "30"], "--plan-stage-mm"),
        (["--stage-mm", "30"], "has no plan of its own"),
        (["--trials", "0"], "--trials"),
        (["--trials", "1000"], "--trials"),
        (["--mass-scale", "9"], "--mass-scale"),
        (["--controller", "foo"], "--controller"),
        (["--gains", "table3"], "--gains"),
        (["--perturbed-stage-mm", "5"], "--perturbed-stage-mm"),
        (["--stage-mm", "nan"], "--stage-mm"),
    ],
)
def test_bad_options_are_refused(bad, fragment, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_info:
        backflip.main([*bad, "--out", str(out)])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith("python -m experiments backflip: error: ") and fragment in captured.err
    assert not out.exists() and list(tmp_path.iterdir()) == []
