"""The benchmark's machinery (not its timings): the trot it replays and the agreement it checks."""

import json

import numpy as np
import pytest

from rfmpc import bench
from rfmpc.config import SIM_TROT_WALK


def test_trot_rollout_walks_with_two_and_four_stance_legs():
    points = bench.trot_operating_points(SIM_TROT_WALK, ticks=150)
    stance_counts = {int(p.reference.contact[0].sum()) for p in points}
    assert stance_counts == {2, 4}
    final = points[-1].state
    assert final.p_com_world[0] > 0.2  # it walked forward
    assert abs(final.v_com_world[0] - points[-1].reference.v_com_world[0, 0]) < 0.1
    assert len({p.state.p_com_world.tobytes() for p in points}) == len(points)  # distinct points


def test_bench_reports_both_pipelines_and_they_agree():
    results = json.loads(json.dumps(bench.measure(12)))  # what --json prints, on fewer ticks
    for key in ("N6", "N10"):
        row = results[key]
        assert row["ticks"] == 12
        assert row["ours_p50_us"] > 0 and row["naive_p50_us"] > 0
        assert np.isfinite(row["ratio_p50"])
        assert row["max_force_diff_N"] < 1e-3


@pytest.mark.parametrize("ticks", ["10", "199", "-1"])
def test_too_few_ticks_are_refused(ticks, capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--ticks", ticks])
    assert exit_info.value.code == 2 and ">= 200" in capsys.readouterr().err


def test_help_names_the_command(capsys):
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--help"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.startswith("usage: python -m rfmpc.bench")
