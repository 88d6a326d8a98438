"""``python -m train.es``: the gait table as a policy and as an SB3 model, the episode cost, a tiny
run with its files, resuming it, and careless input refused."""

from __future__ import annotations

import csv
import json

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401 - registers the ids
from train.benchmark import run_episode
from train.es import (
    COMMAND_VX_INDEX,
    TUNED_ENTRIES,
    ESConfig,
    GaitTable,
    _candidate_costs,
    _jobs,
    candidate_cost,
    episode_cost,
    initial_means,
    main,
    table_from_means,
    table_model,
)  # fmt: skip

KNOTS = (0.2, 0.7, 1.5)


def _table() -> GaitTable:
    rng = np.random.default_rng(0)
    return table_from_means(KNOTS, list(rng.uniform(-1.0, 1.0, size=(len(KNOTS), len(TUNED_ENTRIES)))))


def test_the_speed_command_sits_where_the_table_reads_it():
    env = gymnasium.make("Panther/Trot-v0", backend="srb", command=(0.37, 0.1, -0.2))
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[COMMAND_VX_INDEX : COMMAND_VX_INDEX + 3], [0.37, 0.1, -0.2], atol=1e-7)


def test_the_table_is_piecewise_linear_between_knots_and_constant_beyond():
    table = _table()
    values = np.asarray(table.values)
    np.testing.assert_allclose(table.action(0.7), values[1], atol=1e-7)
    np.testing.assert_allclose(table.action(0.45), 0.5 * (values[0] + values[1]), atol=1e-6)
    np.testing.assert_allclose(table.action(-0.3), values[0], atol=1e-7)
    np.testing.assert_allclose(table.action(3.0), values[2], atol=1e-7)
    assert np.count_nonzero(values[:, 3:15]) == 0  # phase shifts and footholds are not tuned


def test_the_sb3_model_acts_exactly_as_the_table():
    env = gymnasium.make("Panther/Trot-v0", backend="srb", action="gait_preset_footholds_body_swing")
    table = _table()
    model = table_model(table, env)
    obs, _ = env.reset(seed=0)
    for vx in (-0.5, 0.0, 0.2, 0.33, 0.7, 1.1, 1.5, 2.4):
        probe = obs.copy()
        probe[COMMAND_VX_INDEX] = vx
        action, _ = model.predict(probe, deterministic=True)
        np.testing.assert_allclose(action, table(probe), atol=1e-5)


def test_a_fall_costs_more_than_any_survival_and_an_early_fall_more_than_a_late_one():
    survived = {"survived": True, "cost_of_transport": 0.4, "mean_vel_error_mps": 0.05}
    slow = dict(survived, mean_vel_error_mps=0.17)
    early = {"survived": False, "fell_at_s": 1.0, "cost_of_transport": 0.3, "mean_vel_error_mps": 0.1}
    late = dict(early, fell_at_s=8.0)
    assert episode_cost(survived, 10.0) == pytest.approx(0.4)
    assert episode_cost(slow, 10.0) == pytest.approx(0.4 + 10.0 * 0.1)
    assert episode_cost(survived, 10.0) < episode_cost(late, 10.0) < episode_cost(early, 10.0)


def test_a_tiny_run_writes_its_model_and_resumes(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["--out", str(out), "--knots", "0.4", "--population", "4", "--seconds", "0.5", "--workers", "2"]
    assert main([*argv, "--generations", "1"]) == 0
    assert main([*argv, "--generations", "2", "--resume", str(out / "checkpoint.pkl")]) == 0
    with open(out / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["generation"] for row in rows] == ["0", "1"]
    saved = json.loads((out / "table.json").read_text())
    assert saved["generations_done"] == 2 and saved["episodes"] == 3 + 2 * 4 and saved["knots_mps"] == [0.4]
    assert saved["start"][0]["preset"] in ("own gait", "running_trot", "bound")
    meta = json.loads((out / "model.meta.json").read_text())
    assert meta["action"] == "gait_preset_footholds_body_swing" and meta["backend"] == "pybullet"
    assert (out / "curve.png").stat().st_size > 0
    result = run_episode("speed-sweep", str(out / "model.zip"), 5, 0, {"vx_mps": 0.4}, "srb", 0.5)
    assert result["survived"]  # the benchmark built the env on the policy's own action space
    with pytest.raises(SystemExit) as error:
        main([*argv[:2], "--knots", "0.5", "--population", "4", "--resume", str(out / "checkpoint.pkl")])
    assert error.value.code == 2 and "was trained with" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["--knots", "1.0", "0.5"],
        ["--population", "2"],
        ["--sigma", "0"],
        ["--seconds", "-1"],
        ["--resume", "/no/such/checkpoint.pkl"],
        ["--generations", "200", "--population", "8"],
        ["--generations", "40", "--population", "8", "--episodes-per-candidate", "4"],
        ["--episodes-per-candidate", "0"],
        ["--task", "backflip"],
        ["--action", "residual"],
        ["--seed", "10000"],
    ],
)
def test_careless_input_exits_with_status_2_and_one_line(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as error:
        main(["--out", str(tmp_path / "x"), *argv])
    assert error.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err


def test_init_starts_the_search_at_a_saved_table_and_refuses_other_knots(tmp_path, capsys):
    init = tmp_path / "table.json"
    values = np.zeros((1, 18))
    values[0, 15] = 0.4  # an 18-entry table: the swing entry starts at 0
    init.write_text(json.dumps({"knots_mps": [0.4], "values": values.tolist()}))
    means = initial_means(str(init), (0.4,))
    assert means[0][list(TUNED_ENTRIES).index(15)] == pytest.approx(0.4) and means[0][-1] == 0.0
    out = tmp_path / "run"
    argv = ["--out", str(out), "--knots", "0.4", "--population", "4", "--seconds", "0.3", "--workers", "1"]
    assert main([*argv, "--generations", "1", "--init", str(init)]) == 0
    saved = json.loads((out / "table.json").read_text())
    assert saved["episodes"] == 4 and saved["start"][0]["init"] == str(init)  # no preset probe
    with pytest.raises(SystemExit) as error:
        main([*argv[:2], "--knots", "0.5", "--init", str(init)])
    assert error.value.code == 2 and "knots" in capsys.readouterr().err


def test_disturbance_candidates_of_a_knot_share_their_draws_at_the_knot_speed():
    config = ESConfig(knots_mps=(-0.3, 0.8), population=4, seed=3, task="disturbances",
                      action="gait_preset_footholds_body_swing_wide", episodes_per_candidate=3)  # fmt: skip
    rng = np.random.default_rng(1)
    candidates = [list(rng.uniform(-1, 1, (4, len(TUNED_ENTRIES)))) for _ in config.knots_mps]
    jobs = _jobs(config, 24, candidates)
    assert len(jobs) == 2 * 4 * 3
    episodes = [job[3] for job in jobs]
    assert episodes == list(range(24, 24 + 24))  # each its own reset seed, none reused
    for k, vx in enumerate(config.knots_mps):
        block = jobs[k * 12 : (k + 1) * 12]
        draws = [job[4] for job in block]
        assert all(d["vx_mps"] == vx and len(d["pushes"]) == 2 for d in draws)
        for i in range(4):  # every candidate runs the same three draws, the draws differ
            assert draws[i * 3 : i * 3 + 3] == draws[:3]
            table = block[i * 3][1]
            assert table.action_name == "gait_preset_footholds_body_swing_wide"
            np.testing.assert_allclose(np.asarray(table.values)[0, list(TUNED_ENTRIES)], candidates[k][i])
        assert draws[0]["pushes"] != draws[1]["pushes"]
    assert jobs[0][4] != jobs[12][4]  # the knots draw apart
    speed = _jobs(ESConfig(knots_mps=(0.4,), population=4), 0, [candidates[0]])
    assert [job[4] for job in speed] == [{"vx_mps": 0.4}] * 4 and [job[3] for job in speed] == [0, 1, 2, 3]


def test_a_candidate_costs_the_mean_of_its_episodes():
    fell = {"survived": False, "fell_at_s": 5.0}
    ok = {"survived": True, "cost_of_transport": 0.5, "mean_vel_error_mps": 0.05}
    assert candidate_cost([fell, ok], 10.0) == pytest.approx(0.5 * (15.0 + 0.5))
    config = ESConfig(knots_mps=(0.2, 0.6), population=4, episodes_per_candidate=2)
    results = [ok] * 8 + [fell, ok] + [ok] * 6
    assert _candidate_costs(config, results, 0, 4) == pytest.approx([0.5] * 4)
    assert _candidate_costs(config, results, 1, 4) == pytest.approx([7.75, 0.5, 0.5, 0.5])
