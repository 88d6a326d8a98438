"""``python -m envs.bench``: its JSON is the only thing on stdout, with the documented keys; the
vector env and memory measurements; refused arguments."""

import json
import math

import pytest

from envs import bench


def positive(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value) and value > 0


def test_json_output_is_one_object_with_both_backends(capfd):
    bench.main(["--json", "--seconds", "0.2", "--repeats", "2"])
    out = capfd.readouterr().out  # file-descriptor level: PyBullet's C prints would show here
    results = json.loads(out)
    for backend in ("pybullet", "srb", "pybullet_numpy", "srb_numpy", "pybullet_ground_truth", "srb_vector"):
        assert set(results[backend]) >= {"steps_per_s", "sim_s_per_wall_s"}
        assert results[backend]["steps_per_s"] > 0 and results[backend]["sim_seconds"] == 0.2
        runs = results[backend]["sim_s_per_wall_s_runs"]
        assert len(runs) == 2 and min(runs) <= results[backend]["sim_s_per_wall_s"] <= max(runs)
        assert positive(results[backend]["sim_s_per_cpu_s"]) and positive(
            results[backend]["cpu_s_per_wall_s"]
        )
    vector = results["srb_vector"]
    assert vector["num_envs"] == 16
    # summed over 16 robots of 5 decisions each (0.2 s)
    assert vector["steps_per_s"] == pytest.approx(vector["sim_s_per_wall_s"] / 0.04, rel=0.01)
    assert "memory" not in results


def test_memory_option_reports_rss_per_env_and_growth_per_backend(capfd):
    argv = ["--json", "--seconds", "0.08", "--repeats", "1", "--vector-envs", "2"]
    bench.main([*argv, "--memory", "--memory-envs", "2", "--memory-steps", "30"])
    results = json.loads(capfd.readouterr().out)
    assert results["srb_vector"]["num_envs"] == 2
    memory = results["memory"]
    assert set(memory) == {"pybullet", "srb"}
    for m in memory.values():
        assert m["envs"] == 2 and m["steps"] == 30
        assert positive(m["rss_per_env_mib"]) and positive(m["rss_after_warmup_mib"])
        assert positive(m["rss_after_steps_mib"]) and math.isfinite(m["rss_growth_mib"])
        assert m["rss_growth_mib"] == pytest.approx(
            m["rss_after_steps_mib"] - m["rss_after_warmup_mib"], abs=0.1
        )
    # a PyBullet world with its robot holds far more memory than the SRB plant
    assert memory["pybullet"]["rss_per_env_mib"] > memory["srb"]["rss_per_env_mib"]


def test_the_table_lists_the_vector_env_and_the_memory(capfd, monkeypatch):
    def fake_footprint(envs_added, steps, progress=None):
        row = {"rss_per_env_mib": 1.5, "envs": envs_added, "rss_after_warmup_mib": 80.0,
               "rss_after_steps_mib": 80.5, "rss_growth_mib": 0.5, "steps": steps}  # fmt: skip
        return {backend: row for backend in bench.MEMORY_BACKENDS}

    monkeypatch.setattr(bench, "measure_memory", fake_footprint)
    bench.main(
        ["--seconds", "0.08", "--repeats", "1", "--vector-envs", "3", "--memory", "--memory-steps", "7"]
    )
    out = capfd.readouterr().out
    assert "srb_vector (3)" in out and "150.0" in out and "sim s / CPU s" in out
    assert "RSS/env MiB" in out and "growth over 7 decisions" in out


def test_rss_is_read_from_proc():
    assert bench.rss_bytes() > 2**20


@pytest.mark.parametrize("option", ["--repeats", "--vector-envs", "--memory-envs", "--memory-steps"])
def test_a_count_below_one_is_a_usage_error_naming_the_option(option, capsys):
    with pytest.raises(SystemExit) as info:
        bench.main([option, "0"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and f"argument {option}: must be an integer >= 1, got 0" in err
