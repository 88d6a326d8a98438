"""The one fall check, by hand-built states."""

import math

import numpy as np
import pytest

from rfmpc.errors import ConfigError
from rfmpc.fall import LOCOMOTION_FALL, STUDY_FALL, FallLimits, has_fallen
from rfmpc.so3 import rot_x, rot_y
from rfmpc.srb import BodyState


def body(z: float, rotation=None) -> BodyState:
    return BodyState(
        np.array([0.3, -0.1, z]), np.zeros(3), np.eye(3) if rotation is None else rotation, np.zeros(3)
    )


def test_height_and_tilt_limits():
    assert not has_fallen(body(0.2), LOCOMOTION_FALL)
    assert has_fallen(body(0.09), LOCOMOTION_FALL) and not has_fallen(body(0.09), STUDY_FALL)
    assert has_fallen(body(0.2, rot_x(1.05)), LOCOMOTION_FALL) and not has_fallen(
        body(0.2, rot_x(0.95)), LOCOMOTION_FALL
    )
    assert not has_fallen(body(0.2, rot_y(1.5)), STUDY_FALL) and has_fallen(
        body(0.2, rot_y(1.65)), STUDY_FALL
    )


def test_against_a_raised_or_sloped_ground():
    assert has_fallen(body(0.15), LOCOMOTION_FALL, ground_point_world=(0.0, 0.0, 0.06))
    normal = rot_y(-0.5) @ np.array([0.0, 0.0, 1.0])  # a slope rising toward +x
    on_slope = body(0.3 * math.tan(0.5) + 0.2 / math.cos(0.5), rot_y(-0.5))
    assert not has_fallen(on_slope, LOCOMOTION_FALL, (0.0, 0.0, 0.0), normal)
    assert has_fallen(body(0.2, rot_y(-0.5) @ rot_y(1.2)), LOCOMOTION_FALL, (0.0, 0.0, 0.0), normal)
    low = body(0.3 * math.tan(0.5) + 0.05 / math.cos(0.5), rot_y(-0.5))  # 5 cm above the slope
    assert has_fallen(low, LOCOMOTION_FALL, (0.0, 0.0, 0.0), normal) and not has_fallen(low, LOCOMOTION_FALL)


def test_a_non_finite_state_has_fallen():
    assert has_fallen(body(np.nan), LOCOMOTION_FALL)


def test_limits_are_checked():
    with pytest.raises(ConfigError):
        FallLimits(max_tilt_rad=0.0)
