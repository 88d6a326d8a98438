import pytest

from rfmpc.errors import ConfigError
from rfmpc.timing import LoopTiming


def test_ratios_of_the_table_ii_rates():
    timing = LoopTiming.from_rates(250.0)
    assert timing.physics_steps_per_mpc == 4
    assert timing.mpc_ticks_per_decision == 10
    assert timing.physics_steps_per_decision == 40
    assert LoopTiming.from_rates(100.0, decisions_per_s=20.0).physics_steps_per_decision == 50


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mpc_dt_s": 0.0025},  # 2.5 physics steps
        {"decision_dt_s": 0.01},  # 2.5 MPC ticks
        {"physics_dt_s": -0.001},
        {"mpc_dt_s": 0.0005},  # faster than physics
    ],
)
def test_inconsistent_rates_are_rejected(kwargs):
    with pytest.raises(ConfigError):
        LoopTiming(**kwargs)
