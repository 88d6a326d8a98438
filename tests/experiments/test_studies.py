"""Every study runs from its command line and writes its metrics and plots; the claims that
reproduce are checked on the full runs (marked slow, still run in CI)."""

import json

import numpy as np
import pytest

from experiments import bound, linearization_schemes, singularity_sweep, trot
from experiments.__main__ import STUDIES


def load(path):
    return json.loads((path / "metrics.json").read_text())


def test_every_study_is_registered():
    expected = {"pose-demo", "singularity-sweep", "trot", "bound", "linearization-schemes", "twist-jump"}
    assert expected <= set(STUDIES)


def test_trot_short_run(tmp_path):
    trot.main(["--out", str(tmp_path), "--seconds", "0.5", "--vx", "0.1"])
    metrics = load(tmp_path)
    assert metrics["survived"] is True
    assert set(metrics) >= {"max_vel_dev_mps", "max_orient_dev_rad", "survived"}
    assert np.isfinite(metrics["max_vel_dev_mps"])
    assert (tmp_path / "trot.png").exists()


def test_singularity_sweep_short_run(tmp_path):
    singularity_sweep.main(["--out", str(tmp_path), "--poses", "2", "--seconds", "0.3"])
    metrics = load(tmp_path)
    for name in ("rfmpc", "eampc"):
        assert set(metrics[name]) >= {"max_com_dev_near_m", "max_com_dev_far_m"}
    assert (tmp_path / "singularity_sweep.png").exists()


def test_bound_short_run(tmp_path):
    bound.main(["--out", str(tmp_path), "--seconds", "1.2", "--vx", "0.5"])
    metrics = load(tmp_path)
    assert metrics["survived"] is True
    assert set(metrics) >= {"mean_vel_error_last_s_mps", "max_vel_error_last_s_mps", "survived"}
    assert (tmp_path / "bound.png").exists()


def test_linearization_schemes_short_run(tmp_path):
    linearization_schemes.main(["--out", str(tmp_path), "--seconds", "0.3"])
    metrics = load(tmp_path)
    for scheme in ("scheme1", "scheme2"):
        assert set(metrics[scheme]) >= {"survived", "max_vy_error_mps", "mean_phi"}
        assert metrics[scheme]["survived"] is True  # no push yet at 0.3 s
    assert (tmp_path / "linearization_schemes.png").exists()


def test_disturbance_profile_peaks_at_the_requested_force_at_the_fr_shoulder():
    force = linearization_schemes.lateral_disturbance(27.0)
    samples = [force(t) for t in np.linspace(0.0, 3.0, 3001)]
    peak = max(w.force_world[1] for w in samples if w is not None)
    assert peak == pytest.approx(27.0, rel=1e-4)
    assert force(0.2) is None and force(2.5) is None
    pushed = next(w for w in samples if w is not None)
    np.testing.assert_allclose(pushed.point_body, [0.1505, -0.094, 0.0])


@pytest.mark.slow
def test_full_trot_meets_the_papers_bounds(tmp_path):
    metrics = trot.main(["--out", str(tmp_path)])
    assert metrics["survived"]
    assert metrics["max_vel_dev_mps"] <= 0.1
    assert metrics["max_orient_dev_rad"] <= 0.02


@pytest.mark.slow
def test_full_bound_tracks_two_and_a_half_metres_per_second(tmp_path):
    metrics = bound.main(["--out", str(tmp_path)])
    assert metrics["survived"]
    assert metrics["mean_vel_error_last_s_mps"] < 0.25
    assert metrics["periodicity_max_section_jump"] < 0.1


@pytest.mark.slow
def test_full_scheme_comparison_scheme_two_recovers_scheme_one_fails(tmp_path):
    metrics = linearization_schemes.main(["--out", str(tmp_path)])
    assert metrics["scheme2"]["survived"]
    assert not metrics["scheme1"]["survived"]
    assert metrics["scheme1"]["mean_phi"] > 3 * metrics["scheme2"]["mean_phi"]


def test_twist_jump_runs_all_three_controllers(tmp_path):
    from experiments import twist_jump

    metrics = twist_jump.main(["--out", str(tmp_path)])
    for name in ("open_loop", "rfmpc", "eampc"):
        assert set(metrics[name]) >= {"max_ep_m", "max_eR_rad", "min_kappa_inv", "landed"}
    assert metrics["open_loop"]["max_eR_rad"] < 1e-9  # the reference is the open-loop plant itself
    assert metrics["rfmpc"]["min_kappa_inv"] < 0.1
    assert (tmp_path / "twist_jump.png").exists()
