"""``python -m train.sweep``: bad grids exit 2 with one line before Ray starts; two tiny PPO trials
on a local Ray each write a whole run folder, report their evaluation curve to Tune, and the sweep
writes the summary table; the summary of a failed trial says so."""

from __future__ import annotations

import csv
import json
import os
import sys

import pytest

from tests.cli import exit_2
from train.heldout import read_rows
from train.sweep import combination_rows, format_table, main

PROG = "python -m train.sweep"
TINY = ["--timesteps", "64", "--n-steps", "32", "--batch-size", "32", "--checkpoint-every", "0"]
TINY += ["--eval-every", "32", "--eval-episodes", "1", "--env-kwargs", '{"max_episode_steps": 20}']


@pytest.mark.parametrize(
    ("grid", "expected"),
    [
        (
            ["learning_rate"],
            "--grid 'learning_rate': write NAME=VALUE[,VALUE...] (e.g. learning_rate=3e-4,1e-3)",
        ),
        (["learning_rate="], "--grid 'learning_rate=': write NAME=VALUE"),
        (["learning_rate=1e-3,"], "--grid 'learning_rate=1e-3,': write NAME=VALUE"),
        (["=1"], "--grid '=1': write NAME=VALUE"),
        (["lr=1e-3"], "--grid lr: not a hyperparameter; one of n_envs, learning_rate, gamma"),
        (["seed=1,2"], "--grid seed: not a hyperparameter"),
        (["buffer_size=100,200"], "--grid buffer_size is a hyperparameter of sac, not of ppo"),
        (["learning_rate=2"], "--grid learning_rate: must be a number in (0, 1], got 2"),
        (["gamma=0.9", "gamma=0.8"], "--grid gamma is given twice"),
        (["gamma=0.9,0.90"], "--grid 'gamma=0.9,0.90' repeats a value"),
        (
            ["batch_size=16,24"],
            "--grid batch_size=24: batch_size 24 must divide n_steps x n_envs = 32 x 1 = 32",
        ),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_bad_grids_exit_2_before_anything_starts(grid, expected, tmp_path, capsys):
    line = exit_2(
        main, PROG, ["ppo", *TINY, "--seeds", "0", "--out", str(tmp_path / "s"), "--grid", *grid], capsys
    )
    assert expected in line
    assert os.listdir(tmp_path) == []


def test_other_bad_input(tmp_path, capsys, monkeypatch):
    base = ["sac", "--timesteps", "64", "--seeds", "0", "1", "--out", str(tmp_path / "s")]
    assert "--seeds: must be an integer in [0, 4294967295], got -1" in exit_2(
        main, PROG, ["sac", "--timesteps", "64", "--seeds", "-1", "--out", str(tmp_path / "s")], capsys
    )
    assert "--cpus-per-trial: must be a number > 0, got 0" in exit_2(
        main, PROG, [*base, "--cpus-per-trial", "0"], capsys
    )
    assert "--grid n_steps is a hyperparameter of ppo, not of sac" in exit_2(
        main, PROG, [*base, "--grid", "n_steps=64"], capsys
    )
    (tmp_path / "c.json").write_text('{"resume": "x.zip"}')
    assert "a sweep trains every trial from scratch; leave resume out" in exit_2(
        main, PROG, [*base, "--config", str(tmp_path / "c.json")], capsys
    )
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    line = exit_2(main, PROG, base, capsys)
    assert line == f"{PROG}: error: Ray Tune is not installed: pip install 'ray[tune]' (or the ray extra)"
    assert os.listdir(tmp_path) == ["c.json"]


def test_two_trials_on_a_local_ray_write_the_summary(tmp_path, capsys):
    pytest.importorskip("ray.tune")
    out = tmp_path / "sweep"
    argv = [
        "ppo",
        *TINY,
        "--seeds",
        "5",
        "--grid",
        "learning_rate=3e-4,1e-3",
        "--out",
        str(out),
        "--ray",
        "local",
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].split() == [
        "learning_rate",
        "seeds",
        "final",
        "eval",
        "return",
        "fall",
        "fraction",
        "wall",
        "[s]",
    ]
    assert [line.split()[:2] for line in printed[1:]] == [["0.0003", "1"], ["0.001", "1"]]
    summary = json.loads((out / "summary.json").read_text())
    trials = summary["trials"]
    assert [(t["trial"], t["seed"], t["values"]) for t in trials] == [
        (0, 5, {"learning_rate": 3e-4}),
        (1, 5, {"learning_rate": 1e-3}),
    ]
    for trial in trials:
        folder = out / f"trial_{trial['trial']}"
        assert {"model.zip", "eval.csv", "config.json", "run_info.json", "train_summary.json"} <= set(
            os.listdir(folder)
        )
        config = json.loads((folder / "config.json").read_text())
        assert config["learning_rate"] == trial["values"]["learning_rate"] and config["seed"] == 5
        rows = read_rows(folder / "eval.csv")
        assert [row["timesteps"] for row in rows] == [32, 64] and trial["error"] is None
        assert trial["final_return"] == rows[-1]["mean_return"] and trial["timesteps"] == 64
        assert trial["final_fall_fraction"] == rows[-1]["fall_fraction"] and trial["wall_s"] > 0
        # Tune got every point of the curve, the final one last
        reported = [
            json.loads(line)
            for path in (out / "tune").glob("*/result.json")
            for line in path.read_text().splitlines()
            if json.loads(line)["trial"] == trial["trial"]
        ]
        assert [r["timesteps"] for r in reported] == [32, 64]
        assert reported[-1]["mean_return"] == rows[-1]["mean_return"]
    with open(out / "summary.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [row["learning_rate"] for row in table] == ["0.0003", "0.001"]
    assert float(table[1]["return_mean"]) == trials[1]["final_return"] and table[1]["return_std"] == ""
    assert summary["combinations"][0]["seeds"] == 1
    line = exit_2(main, PROG, argv, capsys)  # the folder now holds a sweep
    assert line.endswith(f"--out {out} already holds a sweep; give a new folder")


def test_the_summary_of_seeds_and_of_a_failed_trial():
    def record(trial, combination, lr, ret, fall, wall, error=None):
        values = {"learning_rate": lr}
        figures = {"final_return": ret, "final_fall_fraction": fall, "wall_s": wall, "error": error}
        return {"trial": trial, "combination": combination, "values": values} | figures

    records = [
        record(0, 0, 3e-4, 100.0, 0.0, 10.0),
        record(1, 0, 3e-4, 110.0, 0.5, 14.0),
        record(2, 1, 1e-3, None, None, None, error="RuntimeError: boom"),
    ]
    rows = combination_rows(records)
    assert rows[0]["seeds"] == 2 and rows[0]["return_mean"] == 105.0
    assert rows[0]["return_std"] == pytest.approx(7.0711, abs=1e-4) and rows[0]["fall_std"] == pytest.approx(
        0.3536, abs=1e-4
    )
    assert rows[1] == {"learning_rate": 1e-3, "seeds": 0} | dict.fromkeys(
        ["return_mean", "return_std", "fall_mean", "fall_std", "wall_s_mean", "wall_s_std"]
    )
    lines = format_table(rows, ["learning_rate"]).splitlines()
    assert lines[1].split() == ["0.0003", "2", "105.0", "±", "7.1", "0.25", "±", "0.35", "12", "±", "3"]
    assert lines[2].split() == ["0.001", "0", "failed", "failed", "failed"]
