"""The command line of ``python -m experiments``: help, and every invalid input answered with one
line on stderr, exit status 2 and nothing written; metrics that are honest about falls."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from experiments import report, trot
from experiments.__main__ import STUDIES, main
from rfmpc.reference import PlanarCommand

REPO_ROOT = Path(__file__).resolve().parents[2]


def run_cli(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "experiments", *args],
        capture_output=True, text=True, cwd=REPO_ROOT, timeout=120,
    )  # fmt: skip


def assert_rejected(capsys, tmp_path: Path, argv: list[str], *fragments: str) -> str:
    """``main(argv + ["--out", tmp_path/out])`` exits 2 with one line on stderr naming the
    fragments, prints nothing on stdout and creates nothing."""
    out = tmp_path / "out"
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(out)])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.endswith("\n") and captured.err.count("\n") == 1, captured.err
    for fragment in fragments:
        assert fragment in captured.err, captured.err
    assert not out.exists()
    assert sorted(tmp_path.rglob("*")) == before
    return captured.err


# --- help and the dispatcher -------------------------------------------------------------------


def test_dispatcher_help_lists_every_study_with_its_description_and_exits_0():
    for flag in ("--help", "-h"):
        result = run_cli([flag])
        assert result.returncode == 0, result.stderr
        assert result.stderr == ""
        assert "usage: python -m experiments <study>" in result.stdout
        for name, study in STUDIES.items():
            line = next(line for line in result.stdout.splitlines() if line.strip().startswith(name + " "))
            assert sys.modules[study.__module__].__doc__.splitlines()[0] in line


def test_dispatcher_help_in_process(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["-h"])
    assert exit_info.value.code == 0
    assert "twist-jump" in capsys.readouterr().out


def test_study_help_shows_its_full_name_and_exits_0():
    result = run_cli(["trot", "--help"])
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: python -m experiments trot")
    assert "--vx" in result.stdout and "--seconds" in result.stdout


@pytest.mark.parametrize("argv", [[], ["no-such-study"], ["--out", "somewhere"]])
def test_dispatcher_without_a_known_study_is_a_one_line_error(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and "python -m experiments: error:" in captured.err
    assert "trot" in captured.err  # the studies are named


def test_main_defaults_to_sys_argv(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["rfmpc-experiments", "--help"])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code == 0
    assert "singularity-sweep" in capsys.readouterr().out


def test_a_rejected_study_command_from_a_subprocess_exits_2_with_one_line(tmp_path):
    out = tmp_path / "out"
    result = run_cli(["trot", "--vx", "3", "--out", str(out)])
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.count("\n") == 1 and "beyond the walking trot" in result.stderr
    assert not out.exists()


# --- --out -------------------------------------------------------------------------------------


@pytest.mark.parametrize("study", sorted(STUDIES))
def test_out_naming_an_existing_file_is_rejected(study, tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("keep me")
    with pytest.raises(SystemExit) as exit_info:
        main([study, "--out", str(target)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a file, not a folder" in err
    assert target.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_out_below_an_existing_file_is_rejected(tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("")
    with pytest.raises(SystemExit) as exit_info:
        main(["pose-demo", "--out", str(target / "sub")])
    assert exit_info.value.code == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_in_a_read_only_folder_is_rejected(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        with pytest.raises(SystemExit) as exit_info:
            main(["trot", "--out", str(locked / "out")])
        assert exit_info.value.code == 2
        assert "not writable" in capsys.readouterr().err
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


# --- every numeric option of every study -------------------------------------------------------

EDGES = [
    # trot: commands beyond the gait, durations
    (["trot", "--vx", "3"], ["beyond the walking trot", "0.15 m clip", "|vx|, |vy| <= 1 m/s"]),
    (["trot", "--vx", "-1.2"], ["beyond the walking trot"]),
    (["trot", "--vx", "0", "--vy", "1.2"], ["beyond the walking trot"]),
    (["trot", "--vx", "0", "--yaw-rate", "7"], ["beyond the walking trot", "5.92 rad/s"]),
    (["trot", "--vx", "0.5", "--yaw-rate", "5"], ["beyond the walking trot"]),
    (["trot", "--vx", "nan"], ["--vx", "not a finite number"]),
    (["trot", "--vy", "inf"], ["--vy", "not a finite number"]),
    (["trot", "--vx", "fast"], ["--vx", "not a number"]),
    (["trot", "--seconds", "0"], ["--seconds", "got 0"]),
    (["trot", "--seconds", "-1"], ["--seconds", "got -1"]),
    (["trot", "--seconds", "0.5"], ["--seconds", "ramp", "ends at 1 s"]),
    (["trot", "--seconds", "1e9"], ["--seconds", "600"]),
    (["trot", "--no-such-option"], ["unrecognized arguments"]),
    # bound
    (["bound", "--vx", "5"], ["--vx", "3.92", "span of Panther's legs"]),
    (["bound", "--vx=-inf"], ["--vx", "not a finite number"]),
    (["bound", "--vx", "-inf"], ["--vx", "expected one argument"]),
    (["bound", "--seconds", "1"], ["--seconds", "(1, 600]", "last second"]),
    (["bound", "--seconds", "-2"], ["--seconds"]),
    (["bound", "--seconds", "0"], ["--seconds"]),
    # singularity-sweep
    (["singularity-sweep", "--poses", "1"], ["--poses", "[2, 1000]"]),
    (["singularity-sweep", "--poses", "0"], ["--poses"]),
    (["singularity-sweep", "--poses", "2.5"], ["--poses", "invalid int value"]),
    (["singularity-sweep", "--poses", "100000"], ["--poses"]),
    (["singularity-sweep", "--seconds", "0"], ["--seconds", "control period"]),
    (["singularity-sweep", "--seconds", "-0.5"], ["--seconds"]),
    (["singularity-sweep", "--seconds", "0.001"], ["--seconds"]),
    (["singularity-sweep", "--start-tilt-rad", "2"], ["--start-tilt-rad"]),
    (["singularity-sweep", "--start-tilt-rad", "nan"], ["--start-tilt-rad", "not a finite number"]),
    # twist-jump
    (["twist-jump", "--slope-deg", "80"], ["--slope-deg", "[0, 80)"]),
    (["twist-jump", "--slope-deg", "-5"], ["--slope-deg"]),
    (["twist-jump", "--slope-deg", "nan"], ["--slope-deg", "not a finite number"]),
    # linearization-schemes
    (["linearization-schemes", "--disturbance-N", "-1"], ["--disturbance-N", "weight"]),
    (["linearization-schemes", "--disturbance-N", "1000"], ["--disturbance-N"]),
    (["linearization-schemes", "--disturbance-N", "inf"], ["--disturbance-N", "not a finite number"]),
    (["linearization-schemes", "--vx", "10"], ["--vx", "3.92"]),
    (["linearization-schemes", "--seconds", "0"], ["--seconds", "Phi"]),
    (["linearization-schemes", "--seconds", "0.05"], ["--seconds", "0.07"]),
    (["linearization-schemes", "--seconds", "-3"], ["--seconds"]),
    # pose-demo
    (["pose-demo", "--hold", "0"], ["--hold", "control period"]),
    (["pose-demo", "--hold", "-1"], ["--hold"]),
    (["pose-demo", "--hold", "0.001"], ["--hold"]),
    (["pose-demo", "--hold", "1000"], ["--hold", "60"]),
]


@pytest.mark.parametrize(("argv", "fragments"), EDGES, ids=[" ".join(a) for a, _ in EDGES])
def test_invalid_options_are_one_line_errors_and_write_nothing(argv, fragments, tmp_path, capsys):
    err = assert_rejected(capsys, tmp_path, argv, *fragments)
    assert err.startswith(f"python -m experiments {argv[0]}: error: ")


def test_the_limits_themselves_are_accepted():
    assert trot.reach_problem(PlanarCommand(1.0, 0.0, 0.0)) is None
    assert trot.reach_problem(PlanarCommand(-1.0, 1.0, 0.0)) is None
    speed, yaw_rate = trot.command_limits()
    assert speed == pytest.approx(1.0) and yaw_rate == pytest.approx(5.92, abs=0.01)
    assert trot.reach_problem(PlanarCommand(0.0, 0.0, yaw_rate)) is None
    assert trot.reach_problem(PlanarCommand(0.0, 0.0, 1.01 * yaw_rate)) is not None


# --- honest metrics ----------------------------------------------------------------------------


def floats(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from floats(v)
    elif isinstance(value, list):
        for v in value:
            yield from floats(v)
    elif isinstance(value, float):
        yield value


def test_a_surviving_trot_has_finite_metrics_in_valid_json(tmp_path):
    metrics = trot.main(["--out", str(tmp_path), "--vx", "0.2", "--seconds", "0.6"])
    assert metrics["survived"] is True and metrics["fell_at_s"] is None
    assert all(math.isfinite(x) for x in floats(metrics))
    written = json.loads((tmp_path / "metrics.json").read_text())  # strict JSON: no NaN
    for key in ("max_vel_dev_mps", "max_orient_dev_rad", "mean_abs_vel_dev_mps"):
        assert isinstance(written[key], float) and math.isfinite(written[key])
    assert written["deviation_window_s"][0] >= trot.ramp_end_s(PlanarCommand(0.2))


def test_a_trot_that_falls_before_its_ramp_ends_says_so_with_finite_metrics():
    command = PlanarCommand(3.0)  # beyond the command line's limit; the ramp would end at 6 s
    rollout = trot.simulate(command, 6.5)
    metrics = trot.metrics_of(rollout, command)
    assert metrics["survived"] is False and metrics["within_paper_bounds"] is False
    assert metrics["fell_at_s"] is not None and metrics["fell_at_s"] < metrics["ramp_end_s"]
    assert metrics["deviation_window_s"] == [0.0, metrics["fell_at_s"]]
    assert all(math.isfinite(x) for x in floats(metrics))


def test_write_metrics_stores_non_finite_values_as_null(tmp_path):
    report.write_metrics(tmp_path, {"a": float("nan"), "b": {"c": np.float64(np.inf)}, "d": 1.5})
    assert json.loads((tmp_path / "metrics.json").read_text()) == {"a": None, "b": {"c": None}, "d": 1.5}


# --- plots and progress --------------------------------------------------------------------------


def test_identical_ground_reaction_forces_share_one_labelled_curve():
    t = np.linspace(0.0, 1.0, 11)
    forces = np.zeros((11, 4, 3))
    forces[:, 0, 2] = forces[:, 1, 2] = np.sin(t)  # FL = FR
    forces[:, 2, 2] = forces[:, 3, 2] = np.cos(t)  # HL = HR
    fig, ax = plt.subplots()
    report.plot_vertical_forces(ax, t, forces)
    assert [text.get_text() for text in ax.get_legend().get_texts()] == ["FL = FR", "HL = HR"]
    plt.close(fig)


def test_robust_ylim_ignores_outliers_and_says_so():
    values = np.r_[np.full(200, 1.0) + 0.01 * np.arange(200) / 200, 50.0]
    fig, ax = plt.subplots()
    ax.plot(values)
    assert report.robust_ylim(ax, values) == 1
    assert ax.get_ylim()[1] < 5.0
    ax.legend()
    assert any("percentiles 1-99" in text.get_text() for text in ax.get_legend().get_texts())
    plt.close(fig)


def test_singularity_sweep_prints_no_progress_bar_when_piped_and_notes_identical_ea_mpc(tmp_path):
    out = tmp_path / "sweep"
    result = run_cli(["singularity-sweep", "--poses", "2", "--seconds", "0.05", "--out", str(out)])
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert "it/s" not in result.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["eampc_yaw_only_identical_to_full"] is True  # level start: a pure pitch motion
    assert (out / "singularity_sweep.png").exists()


def test_twist_jump_reoptimize_without_casadi_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    import importlib.util

    real_find_spec = importlib.util.find_spec

    def find_spec(name, *args, **kwargs):
        return None if name == "casadi" else real_find_spec(name, *args, **kwargs)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    assert_rejected(capsys, tmp_path, ["twist-jump", "--reoptimize"], "needs CasADi", "trajopt")


def test_backflip_plan_writes_its_plot_plan_and_metrics_from_the_cache(tmp_path):
    from experiments import backflip_plan

    metrics = backflip_plan.main(["--stage-mm", "130", "--out", str(tmp_path)])
    assert metrics["source"] == "cache" and metrics["ipopt_status"] == "Solve_Succeeded"
    assert metrics["min_kappa_inv"] < 0.1 and metrics["upright_at_s"] is not None
    for name in ("backflip_plan.png", "backflip_plan.json", "metrics.json"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.parametrize("bad", [["--stage-mm", "500"], ["--stage-mm", "-1"], ["--stage-mm", "8.5"]])
def test_backflip_plan_refuses_stages_it_cannot_build(bad, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "experiments", "backflip-plan", *bad, "--out", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()
