"""The benchmark's machinery (not its timings): the trot it replays and the agreement it checks."""

import json

import numpy as np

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


def test_bench_json_reports_both_pipelines_and_they_agree(capsys):
    bench.main(["--json", "--ticks", "12"])
    results = json.loads(capsys.readouterr().out)
    for key in ("N6", "N10"):
        row = results[key]
        assert row["ticks"] == 12
        assert row["ours_p50_us"] > 0 and row["naive_p50_us"] > 0
        assert np.isfinite(row["ratio_p50"])
        assert row["max_force_diff_N"] < 1e-3
