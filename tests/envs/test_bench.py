"""``python -m envs.bench``: its JSON is the only thing on stdout, with the documented keys."""

import json

from envs import bench


def test_json_output_is_one_object_with_both_backends(capfd):
    bench.main(["--json", "--seconds", "0.2", "--repeats", "2"])
    out = capfd.readouterr().out  # file-descriptor level: PyBullet's C prints would show here
    results = json.loads(out)
    for backend in ("pybullet", "srb", "pybullet_ground_truth"):
        assert set(results[backend]) >= {"steps_per_s", "sim_s_per_wall_s"}
        assert results[backend]["steps_per_s"] > 0 and results[backend]["sim_seconds"] == 0.2
        runs = results[backend]["sim_s_per_wall_s_runs"]
        assert len(runs) == 2 and min(runs) <= results[backend]["sim_s_per_wall_s"] <= max(runs)
