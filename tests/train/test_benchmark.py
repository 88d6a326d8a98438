"""``python -m train.benchmark``: seeded draws shared by every policy, the measures of each episode,
the preset and best-preset baselines, and careless input refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from train.benchmark import BENCHMARKS, best_preset_choices, draw_conditions, main


def test_the_same_seed_draws_the_same_conditions_for_every_policy():
    benchmark = BENCHMARKS["disturbances"]
    first = [draw_conditions(benchmark, benchmark.ranges, 7, k) for k in range(20)]
    again = [draw_conditions(benchmark, benchmark.ranges, 7, k) for k in range(20)]
    assert first == again and first != [draw_conditions(benchmark, benchmark.ranges, 8, k) for k in range(20)]
    for conditions in first:
        for name, (low, high) in benchmark.ranges.items():
            if name != "push_N":
                assert low <= conditions[name] <= high
        pushes = conditions["pushes"]
        assert len(pushes) == 2 and all(40.0 <= p["magnitude_N"] <= 110.0 for p in pushes)
        assert 2.0 <= pushes[0]["start_s"] and pushes[1]["start_s"] >= pushes[0]["start_s"] + 0.5
        assert pushes[1]["start_s"] + 0.2 <= 9.2


def test_speed_sweep_on_the_srb_plant_measures_every_episode(tmp_path):
    metrics = main(
        [
            "speed-sweep",
            "--episodes",
            "3",
            "--seed",
            "1",
            "--backend",
            "srb",
            "--seconds",
            "4",
            "--workers",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    episodes = metrics["per_episode"]
    assert [e["episode"] for e in episodes] == [0, 1, 2] and metrics["episodes"] == 3
    for episode in episodes:
        assert 0.2 <= episode["conditions"]["vx_mps"] <= 1.6 and isinstance(episode["survived"], bool)
        assert math.isnan(episode["cost_of_transport"])  # the SRB plant has no joints
    survivors = [e["mean_vel_error_mps"] for e in episodes if e["survived"]]
    if survivors:
        assert metrics["mean_vel_error_mps"] == pytest.approx(np.mean(survivors))
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["survival_rate"] == metrics["survival_rate"] and (tmp_path / "benchmark.png").exists()


def test_a_slow_trot_on_pybullet_has_a_cost_of_transport(tmp_path):
    metrics = main(
        [
            "speed-sweep",
            "--episodes",
            "1",
            "--seed",
            "0",
            "--speed",
            "0.3",
            "0.3",
            "--seconds",
            "3",
            "--out",
            str(tmp_path),
        ]
    )
    episode = metrics["per_episode"][0]
    assert episode["survived"] and episode["conditions"]["vx_mps"] == pytest.approx(0.3)
    assert episode["mean_vel_error_mps"] < 0.1  # measured 0.023 after the ramp
    assert 0.1 < episode["cost_of_transport"] < 2.0  # measured 0.37


def test_the_backflip_benchmark_counts_landings(tmp_path):
    metrics = main(["backflip", "--episodes", "2", "--seed", "0", "--out", str(tmp_path)])
    assert metrics["success_rate"] == 1.0  # measured: 4 of 4 landed over the range with seed 0
    for episode in metrics["per_episode"]:
        assert episode["success"] is True and 50.0 <= episode["conditions"]["stage_mm"] <= 150.0


def test_best_preset_takes_the_preset_that_survived_near_the_condition():
    ranges = {"vx_mps": (0.0, 2.0)}

    def run(vx, survived, cost=1.0):
        return {"conditions": {"vx_mps": vx}, "survived": survived, "cost_of_transport": cost}

    calibration = {
        "walking_trot": [run(v, v < 1.0, 0.5) for v in np.linspace(0.0, 2.0, 21)],
        "running_trot": [run(v, True, 0.9) for v in np.linspace(0.0, 2.0, 21)],
    }
    choices = best_preset_choices(calibration, [{"vx_mps": 0.3}, {"vx_mps": 1.7}], ranges)
    assert choices == ["walking_trot", "running_trot"]  # cheaper where both survive, else the survivor


def test_preset_policies_run_their_own_gait(tmp_path):
    metrics = main(
        [
            "speed-sweep",
            "--policy",
            "preset:bound",
            "--episodes",
            "1",
            "--backend",
            "srb",
            "--seconds",
            "1",
            "--out",
            str(tmp_path),
        ]
    )
    assert metrics["policy"] == "preset:bound" and len(metrics["per_episode"]) == 1


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["jump", "--out", "OUT"], "invalid choice"),
        (["backflip", "--speed", "0", "1", "--out", "OUT"], "--speed does not apply to backflip"),
        (["speed-sweep", "--speed", "1", "0", "--out", "OUT"], "needs LO <= HI"),
        (["backflip", "--policy", "preset:bound", "--out", "OUT"], "needs a velocity task"),
        (["speed-sweep", "--policy", "preset:gallop", "--out", "OUT"], "preset:NAME"),
        (["speed-sweep", "--policy", "missing.zip", "--out", "OUT"], "no such file"),
        (["speed-sweep", "--episodes", "0", "--out", "OUT"], "--episodes"),
        (["speed-sweep", "--seconds", "100", "--out", "OUT"], "--seconds"),
    ],
)
def test_careless_input_exits_2_with_one_error_line(argv, fragment, tmp_path, capsys):
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(errors) == 1 and fragment in errors[0]
    assert not (tmp_path / "out").exists()


def test_best_preset_calibrates_on_a_disjoint_seed_and_names_its_choices(tmp_path):
    metrics = main(
        [
            "speed-sweep",
            "--policy",
            "best-preset",
            "--calibration-episodes",
            "2",
            "--episodes",
            "2",
            "--backend",
            "srb",
            "--seconds",
            "1",
            "--seed",
            "5",
            "--out",
            str(tmp_path),
        ]
    )
    assert metrics["calibration"]["seed"] == 5 + 1_000_000
    assert set(metrics["calibration"]["presets"]) == {"walking_trot", "running_trot", "bound"}
    assert all(e["preset"] in ("walking_trot", "running_trot", "bound") for e in metrics["per_episode"])
