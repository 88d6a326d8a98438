"""``python -m train.evaluate``: the metric functions on hand-made traces, short CLI runs, bad input."""

import json
import math

import gymnasium
import imageio_ffmpeg
import numpy as np
import pytest

import envs  # noqa: F401 - registers the ids
from rfmpc import so3
from rfmpc.robot import PANTHER
from train.evaluate import REQUIRED_KEYS, _jsonable, orientation_error, tracking_metrics
from train.evaluate import evaluate as main

PLOTS = ("velocity.png", "orientation.png", "grf.png")


def hand_made_trace() -> dict:
    """Four 0.5 s steps with known errors (see the expected values in the tests)."""
    yaw = 0.3
    R_ref = np.array([so3.rot_z(yaw)] * 4)
    R = np.array(
        [
            so3.rot_z(yaw),
            so3.rot_z(yaw) @ so3.rot_x(0.05),  # roll 0.05 rad
            so3.rot_z(yaw) @ so3.rot_y(-0.08),  # pitch -0.08 rad
            so3.rot_z(yaw + 0.2),  # yaw 0.2 rad: excluded from the orientation deviation
        ]
    )
    return {
        "t": np.array([0.5, 1.0, 1.5, 2.0]),
        "p_com_world": np.array([[0.0, 0, 0.2], [1, 0, 0.2], [1, 1, 0.2], [1, 1, 0.19]]),
        "v_com_world": np.array([[1.0, 0, 0], [1, 0, 0], [1, 0.4, 0], [1, 0, 0]]),
        "v_ref_world": np.array([[1.0, 0, 0], [0.7, 0, 0.5], [1, 0, 0], [1, 0, 0]]),  # z is ignored
        "R_world_from_body": R,
        "R_ref_world_from_body": R_ref,
        "yaw_rate": np.array([0.0, 0.0, 0.0, 0.2]),
        "yaw_rate_ref": np.array([0.0, 0.0, 0.0, -0.1]),
        "forces_world": np.zeros((4, 4, 3)),
        "mpc_solve_ms": np.array([1.0, 2.0, 3.0, 4.0]),
        "qp_failures": np.array([0, 1, 0, 1]),
        "step_wall_s": np.full(4, 0.25),
        "p_start_world": np.array([0.0, 0.0, 0.2]),
        "decision_period_s": np.float64(0.5),
    }


def test_tracking_metrics_of_a_hand_made_trace():
    m = tracking_metrics(hand_made_trace())
    assert m["mean_vel_error_mps"] == pytest.approx((0.0 + 0.3 + 0.4 + 0.0) / 4)
    assert m["max_vel_error_mps"] == pytest.approx(0.4)
    assert m["max_orient_dev_rad"] == pytest.approx(0.08)
    assert m["max_roll_dev_rad"] == pytest.approx(0.05) and m["max_pitch_dev_rad"] == pytest.approx(0.08)
    assert m["max_yaw_rate_error_radps"] == pytest.approx(0.3)
    assert m["mean_yaw_rate_error_radps"] == pytest.approx(0.3 / 4)
    assert m["mean_mpc_solve_ms"] == pytest.approx(2.5) and m["max_mpc_solve_ms"] == pytest.approx(4.0)
    assert m["qp_failures"] == 2 and m["steps"] == 4
    assert m["seconds_simulated"] == pytest.approx(2.0)
    assert m["sim_seconds_per_wall_second"] == pytest.approx(2.0)  # 2 s simulated in 1 s of steps
    assert m["displacement_xy_m"] == pytest.approx(math.sqrt(2.0))
    assert m["path_length_xy_m"] == pytest.approx(2.0)
    assert m["min_height_m"] == pytest.approx(0.19)
    forward = [math.cos(0.3), math.cos(0.3), math.cos(0.3) + 0.4 * math.sin(0.3), math.cos(0.5)]
    assert m["mean_forward_velocity_mps"] == pytest.approx(np.mean(forward))
    assert m["nonfinite_samples"] == 0


def test_orientation_error_is_roll_pitch_yaw_about_the_reference_body_axes():
    trace = hand_made_trace()
    e = orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"])
    expected = [[0, 0, 0], [0.05, 0, 0], [0, -0.08, 0], [0, 0, 0.2]]
    np.testing.assert_allclose(e, expected, atol=1e-12)


def test_non_finite_samples_are_skipped_and_written_as_null():
    trace = hand_made_trace()
    trace["v_com_world"][1] = np.nan
    trace["R_world_from_body"][2] = np.nan
    trace["mpc_solve_ms"][:] = np.inf
    m = tracking_metrics(trace)
    assert m["max_vel_error_mps"] == pytest.approx(0.4)  # samples 0, 2, 3
    assert m["max_orient_dev_rad"] == pytest.approx(0.05)  # samples 0, 1, 3
    assert m["nonfinite_samples"] == 2
    assert math.isnan(m["mean_mpc_solve_ms"])
    written = json.loads(json.dumps(_jsonable({"survived": np.bool_(False), **m}), allow_nan=False))
    assert written["mean_mpc_solve_ms"] is None and written["survived"] is False
    assert written["qp_failures"] == 2


# --- the CLI on short episodes --------------------------------------------------------------------
def _run(tmp_path_factory, name: str, *extra: str) -> tuple[dict, object]:
    out = tmp_path_factory.mktemp(name)
    base = ["--env", "Panther/Trot-v0", "--policy", "baseline", "--seed", "0", "--out", str(out)]
    metrics = main([*base, *extra])
    return metrics, out


@pytest.fixture(scope="module")
def srb_trot(tmp_path_factory):
    return _run(tmp_path_factory, "srb", "--backend", "srb", "--seconds", "2")


def test_srb_trot_writes_sane_metrics_plots_and_trace(srb_trot):
    metrics, out = srb_trot
    written = json.loads((out / "metrics.json").read_text())
    assert written == metrics
    assert set(REQUIRED_KEYS) <= set(written)
    assert written["survived"] is True and written["steps"] == 50 and written["task"] == "trot"
    assert written["backend"] == "srb" and written["command"] == [0.5, 0.0, 0.0] and written["push"] is None
    assert 0.0 < written["mean_vel_error_mps"] < 0.1  # measured 0.041-0.054 (2 s, seed 0); target 0.1
    assert written["mean_vel_error_mps"] <= written["max_vel_error_mps"] < 0.2  # measured 0.085-0.117
    assert 0.0 < written["max_orient_dev_rad"] < 0.05  # measured 0.014-0.022
    assert 0.0 < written["mean_mpc_solve_ms"] < 100.0
    assert written["qp_failures"] == 0
    assert written["sim_seconds_per_wall_second"] > 0.0
    assert 0.5 < written["displacement_xy_m"] < 1.0  # ramp to 0.5 m/s at 0.5 m/s^2: about 0.75 m
    for name in PLOTS:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    trace = np.load(out / "trace.npz")
    assert trace["t"].shape == (200,) and trace["t"][-1] == pytest.approx(1.99)  # 100 Hz MPC ticks
    assert trace["forces_world"].shape == (200, 4, 3) and trace["orientation_error"].shape == (200, 3)
    # The legs carry the weight: the MPC's fz summed over the legs averages M g; the plant's
    # transmitted forces are the commanded ones (friction 1 is not reached).
    weight = PANTHER.mass_kg * 9.81
    assert trace["forces_world"][:, :, 2].sum(axis=1).mean() == pytest.approx(weight, rel=0.05)
    np.testing.assert_allclose(
        trace["measured_forces_world"], trace["forces_world"] * trace["stance"][..., None]
    )
    # the return and the reward terms are the environment's
    assert written["episode_return"] == pytest.approx(sum(written["reward_terms"].values()))
    assert written["episode_return"] == pytest.approx(trace["reward"].sum()) and trace["reward"].shape == (
        50,
    )
    assert written["reward_terms"]["alive"] == pytest.approx(0.2 * 50)


def test_a_lateral_push_raises_the_velocity_error(srb_trot, tmp_path_factory):
    calm, _ = srb_trot
    args = ("--backend", "srb", "--seconds", "2", "--push-N", "20", "--push-at", "1.0")
    pushed, out = _run(tmp_path_factory, "push", *args)
    assert pushed["survived"] is True
    assert pushed["push"] == {"force_world_N": [0.0, 20.0, 0.0], "start_s": 1.0, "duration_s": 0.2}
    assert pushed["max_vel_error_mps"] > calm["max_vel_error_mps"] + 0.1
    trace = np.load(out / "trace.npz")
    assert trace["v_com_world"][:, 1].max() > 0.15  # pushed along world +y


def test_video_on_srb_writes_a_decodable_mp4(tmp_path_factory):
    metrics, out = _run(tmp_path_factory, "video", "--backend", "srb", "--seconds", "0.4", "--video")
    assert metrics["survived"] is True
    reader = imageio_ffmpeg.read_frames(str(out / "video.mp4"))
    meta = next(reader)
    frames = [frame for frame in reader]
    assert meta["size"] == (320, 240) and meta["fps"] == pytest.approx(25.0)
    assert len(frames) == 11  # the frame after reset and one per step
    assert len(set(bytes(f) for f in frames)) > 1  # the robot moves


def test_pybullet_trot_runs(tmp_path_factory):
    metrics, out = _run(tmp_path_factory, "pybullet", "--seconds", "1")
    assert metrics["survived"] is True and metrics["backend"] == "pybullet" and metrics["steps"] == 25
    assert metrics["mean_vel_error_mps"] < 0.1 and metrics["qp_failures"] == 0
    assert (out / "grf.png").exists()


@pytest.mark.parametrize(
    "bad",
    [
        ["--env", "Panther/Gallop-v0"],
        ["--env", "CartPole-v1"],
        ["--seconds", "0"],
        ["--seconds", "-2"],
        ["--seconds", "nan"],
        ["--push-N", "20"],  # no --push-at
        ["--push-N", "20", "--push-at", "1", "--push-duration", "-0.1"],
        ["--push-N", "20", "--push-at", "-1"],
        ["--push-at", "1"],  # no --push-N
        ["--policy", "no/such/model.zip"],
        ["--seed", "-3"],
        ["--seed", "1.5"],
        ["--push-N", "20", "--push-at", "50"],  # after the 1 s run
        ["--command", "100", "0", "0"],
        ["--command", "0", "0", "50"],
        ["--backend", "mujoco"],
        ["--command", "0.5", "0.0"],
        ["--friction", "0"],
        ["--mass-scale", "5"],  # rejected by the environment itself
    ],
)
def test_bad_arguments_exit_with_a_usage_error(bad, tmp_path, capsys):
    out = tmp_path / "run"
    base = ["--env", "Panther/Trot-v0", "--seconds", "1", "--out", str(out), "--backend", "srb"]
    with pytest.raises(SystemExit) as exit_info:
        main(base + bad)  # a repeated option's last value wins
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err
    assert not out.exists()  # nothing written, not even the folder


def test_out_naming_a_file_or_a_text_policy_is_refused(tmp_path, capsys):
    existing = tmp_path / "taken.txt"
    existing.write_text("mine")
    with pytest.raises(SystemExit) as exit_info:
        main(["--env", "Panther/Trot-v0", "--seconds", "1", "--backend", "srb", "--out", str(existing)])
    assert exit_info.value.code == 2 and "is a file" in capsys.readouterr().err
    assert existing.read_text() == "mine"
    with pytest.raises(SystemExit) as exit_info:
        main(["--env", "Panther/Trot-v0", "--seconds", "1", "--backend", "srb", "--policy", str(existing),
              "--out", str(tmp_path / "run")])  # fmt: skip
    assert exit_info.value.code == 2 and not (tmp_path / "run").exists()


def test_a_pose_run_leads_with_the_pose_error(tmp_path, capsys):
    metrics = main(["--env", "Panther/Pose-v0", "--backend", "srb", "--seconds", "1.5", "--command", "0.02",
                    "0.2", "0.1", "--out", str(tmp_path)])  # fmt: skip
    printed = capsys.readouterr().out
    assert printed.splitlines()[1].startswith("  pose error after 1 s") and "velocity error" not in printed
    assert metrics["max_pose_error_settled_rad"] < 0.01 and metrics["max_body_tilt_rad"] > 0.15


@pytest.mark.parametrize(
    "env_id", sorted(i for i in gymnasium.registry if i.startswith("Panther/") and i != "Panther/Backflip-v0")
)
def test_every_panther_id_evaluates_on_srb(env_id, tmp_path):
    metrics = main(["--env", env_id, "--backend", "srb", "--seconds", "0.2", "--out", str(tmp_path)])
    assert metrics["env"] == env_id and metrics["steps"] == 5 and metrics["survived"] is True
    assert all(metrics[key] is not None for key in REQUIRED_KEYS)


def test_a_policy_trained_on_another_env_is_refused_and_its_own_env_runs_it(tmp_path, capsys):
    from train.ppo import main as train

    run = tmp_path / "ppo"
    assert train(["--env", "Panther/Trot-v0", "--backend", "srb", "--timesteps", "64", "--n-steps", "64",
                  "--batch-size", "32", "--seed", "0", "--out", str(run), "--verbose", "0"]) == 0  # fmt: skip
    model = str(run / "model.zip")
    with pytest.raises(SystemExit) as exit_info:
        main(["--env", "Panther/Pose-v0", "--backend", "srb", "--seconds", "0.2", "--policy", model,
              "--out", str(tmp_path / "pose")])  # fmt: skip
    assert exit_info.value.code == 2 and "was trained on Panther/Trot-v0" in capsys.readouterr().err
    assert not (tmp_path / "pose").exists()
    metrics = main(["--env", "Panther/Trot-v0", "--backend", "srb", "--seconds", "0.2", "--policy", model,
                    "--out", str(tmp_path / "trot")])  # fmt: skip
    assert metrics["policy"] == model and metrics["steps"] == 5
