"""rfmpc.stack: the robot stack from Measurement to JointCommand, with no simulator in the process."""

import math
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rfmpc.errors import ConfigError, ShapeError
from rfmpc.gait import WALKING_TROT
from rfmpc.stack import (
    BoundSpec,
    ContactDetection,
    JointCommand,
    LocomotionStack,
    Measurement,
    PoseSpec,
    RampSpec,
    StackConfig,
    StackInputs,
    StateSource,
    preset,
)

REPO = Path(__file__).resolve().parents[2]
FIELDS = ("q", "dq", "imu_quaternion_wxyz", "imu_gyro_body", "imu_specific_force_body")
BLOCKED = ("pybullet", "pybullet_utils", "gymnasium", "torch", "stable_baselines3", "envs", "casadi")

REPLAY = textwrap.dedent(
    """
    import sys

    class Blocked:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in {blocked!r}:
                raise ImportError(f"{{name}} is blocked in this test")

    sys.meta_path.insert(0, Blocked())
    import numpy as np
    from rfmpc.stack import LocomotionStack, Measurement, preset

    record = np.load(sys.argv[1])
    stack = LocomotionStack.from_config(preset("walking_trot"))
    fields = {fields!r}
    def measurement(k):
        return Measurement(float(record["t"][k]), *(record[name][k] for name in fields))
    stack.reset(measurement(0))
    torques = [stack.step(measurement(k)).tau_ff for k in range(len(record["t"]))]
    loaded = sorted(m for m in {blocked!r} if m in sys.modules)
    assert not loaded, loaded
    np.save(sys.argv[2], np.array(torques))
    """
).format(blocked=BLOCKED, fields=FIELDS)


def record_pybullet_trot(steps: int):
    """Measurements of the PyBullet robot under the stack (estimator, observer) and its torques; the
    stack sees what a robot has (no ground truth: it starts from the IMU and the leg kinematics)."""
    pytest.importorskip("pybullet")
    from envs.pybullet_backend import PyBulletBackend

    stack = LocomotionStack.from_config(preset("walking_trot"))
    backend = PyBulletBackend()
    measurement = backend.reset(np.random.default_rng(0), 0.2)
    stack.reset(measurement._replace(ground_truth=None))
    record = {name: [] for name in ("t", *FIELDS)}
    torques = []
    for _ in range(steps):
        for name in FIELDS:
            record[name].append(getattr(measurement, name))
        record["t"].append(measurement.t_s)
        command = stack.step(measurement._replace(ground_truth=None))
        torques.append(command.tau_ff)
        measurement = backend.step(command)
    backend.close()
    return {name: np.array(values) for name, values in record.items()}, np.array(torques), measurement


@pytest.mark.slow
def test_the_stack_replays_recorded_measurements_in_a_process_without_simulator_or_learning_libraries(
    tmp_path,
):
    """The same stack on the same measurements gives the same torques with pybullet, gymnasium,
    torch, SB3, casadi and envs blocked from import: the robot side needs none of them."""
    record, torques, last = record_pybullet_trot(1500)  # 1.5 s: start-up, then trotting
    assert last.ground_truth.p_com_world[0] > 0.25 and last.ground_truth.p_com_world[2] > 0.17  # it walked
    np.savez(tmp_path / "record.npz", **record)
    script = tmp_path / "replay.py"
    script.write_text(REPLAY)
    result = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "record.npz"), str(tmp_path / "torques.npy")],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    replayed = np.load(tmp_path / "torques.npy")
    assert replayed.shape == torques.shape == (1500, 12)
    assert np.abs(torques).max() > 1.0  # real torques, not a zero command
    np.testing.assert_array_equal(replayed, torques)


def test_the_blocker_of_the_replay_really_blocks(tmp_path):
    """The guard of the replay test refuses the imports it names (so the replay test can fail)."""
    script = tmp_path / "guard.py"
    header = REPLAY.split("import numpy as np")[0]
    script.write_text(header + "import gymnasium\n")
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert result.returncode != 0 and "blocked in this test" in result.stderr


def standing_measurement(t_s: float = 0.0, **changes) -> Measurement:
    """A robot at rest on its four feet on z = 0, level, its CoM at the nominal height (ground truth
    and IMU)."""
    from rfmpc.leg import inverse_kinematics
    from rfmpc.robot import PANTHER
    from rfmpc.srb import BodyState

    height = PANTHER.nominal_height_m
    q = np.concatenate(
        [
            inverse_kinematics(
                leg, np.array([0.0, side * PANTHER.abad_offset_m, PANTHER.foot_radius_m - height]), PANTHER
            )
            for leg, side in enumerate((1.0, -1.0, 1.0, -1.0))
        ]
    )
    body = BodyState(
        np.array([0.0, 0.0, height + PANTHER.foot_radius_m]), np.zeros(3), np.eye(3), np.zeros(3)
    )
    fields = {
        "t_s": t_s, "q": q, "dq": np.zeros(12), "imu_quaternion_wxyz": np.array([1.0, 0.0, 0.0, 0.0]),
        "imu_gyro_body": np.zeros(3), "imu_specific_force_body": np.array([0.0, 0.0, 9.81]),
        "ground_truth": body,
    }  # fmt: skip
    fields.update(changes)
    return Measurement(**fields)


def test_a_standing_robot_gets_symmetric_pushing_forces_finite_torques_and_no_pd_gains():
    stack = LocomotionStack.from_config(preset("pose"))
    stack.reset(standing_measurement())
    command = stack.step(standing_measurement())
    assert isinstance(command, JointCommand)
    assert np.isfinite(command.tau_ff).all() and np.abs(command.tau_ff).max() > 0.1
    assert not command.kp.any() and not command.kd.any()
    forces = stack.last_command.mpc.forces_world
    assert (forces[:, 2] > 1.0).all()  # every foot pushes (33 N in all at this first tick, measured)
    np.testing.assert_allclose(forces[[0, 2], 2], forces[[1, 3], 2], atol=1e-6)  # left-right mirror
    for motion in ("pose", "walking_trot"):  # the Python servo step and the fused one
        damped = LocomotionStack.from_config(preset(motion, joint_damping_kd=0.05))
        damped.reset(standing_measurement())
        m = standing_measurement(dq=np.linspace(-1.0, 1.0, 12))
        with_kd = damped.step(m)
        assert not with_kd.kp.any() and (with_kd.kd == 0.05).all()
        np.testing.assert_array_equal(with_kd.dq_des, m.dq)  # damping about the measured rates


@pytest.mark.parametrize(
    "bad",
    [
        {"q": np.full(12, np.nan)},
        {"imu_gyro_body": np.array([0.0, np.inf, 0.0])},
        {"imu_quaternion_wxyz": None},
        {"imu_specific_force_body": np.array([np.nan, 0.0, 0.0])},
        {"q": np.zeros(11)},  # malformed: the wrong shape, a list, a 2-D array
        {"dq": [0.0] * 12},
        {"imu_gyro_body": np.zeros((1, 3))},
        {"tau": np.zeros(13)},
    ],
)
def test_a_non_finite_missing_or_malformed_measurement_gives_the_damping_command_and_leaves_the_estimate(
    bad,
):
    stack = LocomotionStack.from_config(preset("pose"))
    stack.reset(standing_measurement())
    stack.step(standing_measurement(0.0))
    estimate = stack.body
    command = stack.step(standing_measurement(0.001, **bad))
    assert np.isfinite(np.concatenate(command)).all()
    assert not command.tau_ff.any() and (command.kd == stack.config.damping_kd).all() and not command.kp.any()
    assert stack.body is estimate  # nothing was updated from the bad sample
    recovered = stack.step(standing_measurement(0.002))
    assert np.abs(recovered.tau_ff).max() > 0.1 and np.isfinite(stack.body.p_com_world).all()


def test_ground_truth_control_needs_the_ground_truth():
    stack = LocomotionStack.from_config(preset("pose", state_source="ground_truth"))
    stack.reset(standing_measurement())
    command = stack.step(standing_measurement(ground_truth=None))
    assert not command.tau_ff.any() and command.kd.any()


def test_the_driver_law_of_a_joint_command():
    q_des, dq_des = np.full(12, 0.5), np.full(12, -1.0)
    command = JointCommand(q_des, dq_des, np.full(12, 2.0), np.full(12, 0.1), np.full(12, 0.3))
    q, dq = np.zeros(12), np.zeros(12)
    np.testing.assert_allclose(command.torques(q, dq), 0.3 + 2.0 * 0.5 + 0.1 * -1.0)
    pure = JointCommand.torque(np.arange(12.0), q, dq)
    np.testing.assert_array_equal(pure.torques(q + 1.0, dq + 1.0), np.arange(12.0))


def test_measurement_validate_names_the_bad_field():
    assert standing_measurement().validate() is not None
    with pytest.raises(ShapeError, match="imu_gyro_body"):
        standing_measurement(imu_gyro_body=np.zeros(2)).validate()
    with pytest.raises(ShapeError, match="q must be"):
        standing_measurement(q=np.full(12, np.nan)).validate()


@pytest.mark.parametrize("motion", ["pose", "balance", "walking_trot", "running_trot", "bound"])
def test_every_preset_builds_a_stack_that_stands_the_robot(motion):
    config = preset(motion)
    stack = LocomotionStack.from_config(config)
    stack.reset(standing_measurement())
    command = stack.step(standing_measurement())
    assert np.isfinite(command.tau_ff).all() and stack.last_command.mpc.ok
    assert config.timing(0.04).physics_steps_per_mpc == round(1000.0 / config.mpc.rate_hz)


def test_the_sim_presets_are_the_paper_srb_studies():
    config = preset("walking_trot", "sim")
    assert config.state_source is StateSource.GROUND_TRUTH
    assert config.contact_detection is ContactDetection.SCHEDULE
    assert config.leg_mass is None and config.mpc.rate_hz == 100.0 and config.foothold_gain == 0.5
    assert isinstance(preset("bound").reference, BoundSpec) and isinstance(preset("pose").reference, PoseSpec)


def test_configuration_errors_are_clear():
    with pytest.raises(ConfigError, match="motion"):
        preset("moonwalk")
    with pytest.raises(ConfigError, match="gains"):
        preset("pose", "lab")
    with pytest.raises(ConfigError, match="leg_mass"):
        StackConfig(leg_mass=None)
    with pytest.raises(ConfigError, match="state_source"):
        StackConfig(state_source="oracle")
    with pytest.raises(ConfigError, match="solver"):
        StackConfig(qp_solver="no-such-solver")
    with pytest.raises(ConfigError, match="ratio"):
        StackConfig(servo_dt_s=0.003)  # 250 Hz MPC is not a multiple of 3 ms
    with pytest.raises(ConfigError, match="finite"):
        RampSpec(vx_mps=np.nan)
    with pytest.raises(ConfigError, match="preset"):
        preset("pose", not_a_field=1)
    for budget in (0.0, -1.0, np.nan, "1 ms", True):
        with pytest.raises(ConfigError, match="mpc_time_budget_s"):
            StackConfig(mpc_time_budget_s=budget)
    assert StackConfig(mpc_time_budget_s=0.0015).mpc_time_budget_s == 0.0015
    for kd in (-0.1, np.inf):
        with pytest.raises(ConfigError, match="joint_damping_kd"):
            StackConfig(joint_damping_kd=kd)


def test_inputs_retime_the_gait_only_after_the_start_up_stance_and_shift_the_command():
    config = preset("walking_trot", "sim")
    stack = LocomotionStack.from_config(config)
    stack.reset(standing_measurement())
    longer = StackInputs(stance_s=0.36, swing_s=0.15, command_offset=(0.2, 0.0, 0.0), height_offset_m=0.02)
    stack.set_inputs(longer, 0.1)  # still in the start-up stance
    assert stack.gait.params.stance_s == WALKING_TROT.stance_s
    stack.set_inputs(longer, stack.gait.startup_end_s + 0.01)
    assert stack.gait.params.stance_s == 0.36
    assert stack.velocity_command.vx == pytest.approx(config.reference.vx_mps + 0.2)
    stack.set_inputs(StackInputs(), stack.gait.startup_end_s + 0.05)  # back to the gait's own timing
    assert stack.gait.params.stance_s == WALKING_TROT.stance_s


def test_a_swing_height_input_sets_the_next_swings_and_bad_ones_are_refused_changing_nothing():
    stack = LocomotionStack.from_config(preset("walking_trot", "sim"))
    stack.reset(standing_measurement())
    stack.set_inputs(StackInputs(swing_height_m=0.03, height_offset_m=0.01), 0.1)
    assert stack.controller.swing_height_m == 0.03 and stack.body_offsets[0] == 0.01
    for bad in (-0.01, math.nan, math.inf, "0.03", True):
        with pytest.raises(ConfigError, match="swing_height_m"):
            stack.set_inputs(StackInputs(swing_height_m=bad, height_offset_m=0.02), 0.2)
        assert stack.controller.swing_height_m == 0.03 and stack.body_offsets[0] == 0.01
    stack.set_inputs(StackInputs(), 0.3)  # None: the configured apex
    assert stack.controller.swing_height_m == stack.config.swing_height_m


def test_a_stack_config_is_frozen_and_replaceable():
    config = preset("walking_trot")
    with pytest.raises(AttributeError):
        config.foothold_gain = 0.8
    assert replace(config, foothold_gain=0.8).foothold_gain == 0.8


def test_reset_refuses_a_measurement_it_cannot_start_from():
    stack = LocomotionStack.from_config(preset("pose"))
    with pytest.raises(ShapeError, match="IMU orientation or the ground truth"):
        stack.reset(standing_measurement(imu_quaternion_wxyz=None, ground_truth=None))
    with pytest.raises(ShapeError, match="dq"):
        stack.reset(standing_measurement(dq=np.zeros(3)))


def test_without_ground_truth_the_stack_starts_from_the_imu_and_the_leg_kinematics():
    stack = LocomotionStack.from_config(preset("balance"))  # the estimator assumes no ground height
    stack.reset(standing_measurement(ground_truth=None))
    np.testing.assert_allclose(stack.body.p_com_world, [0.0, 0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(stack.body.R_world_from_body, np.eye(3), atol=1e-15)
