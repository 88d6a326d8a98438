"""The backflip on the SRB plant: RF-MPC passes the singular pose, EA-MPC does not hold the plan."""

import pytest

from experiments import backflip_srb


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    return backflip_srb.main(["--stage-mm", "80", "--out", str(tmp_path_factory.mktemp("backflip-srb"))])


def test_rf_mpc_tracks_the_plan_through_the_singular_pose(nominal):
    rf = nominal["rfmpc"]
    assert rf["survived"] and rf["qp_failures"] == 0
    assert rf["min_kappa_inv"] < 0.1  # it really passes the singular pose (measured 0.001)
    assert rf["max_eR_stance_rad"] < 0.1  # measured 0.076
    assert rf["touchdown_eR_rad"] < 0.1 and rf["touchdown_ep_m"] < 0.02  # measured 0.070 rad, 12 mm
    assert rf["logR_y_monotonic"] and not rf["pitch_monotonic"]  # paper Fig. 17 (c)


def test_ea_mpc_drifts_where_kappa_inv_reaches_its_threshold(nominal):
    ea, rf = nominal["eampc"], nominal["rfmpc"]
    assert ea["max_eR_stance_rad"] > 2.5 * rf["max_eR_stance_rad"]  # measured 0.22 rad
    assert ea["touchdown_eR_rad"] > rf["touchdown_eR_rad"] + 0.3  # measured 0.62 rad
    assert ea["min_kappa_inv"] > 5 * rf["min_kappa_inv"]  # it stops short of the singular pose (0.045)


@pytest.mark.parametrize("bad", [["--stage-mm", "90"], ["--mass-scale", "5"], ["--start-stage-mm", "300"]])
def test_bad_options_are_refused(bad, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        backflip_srb.main([*bad, "--out", str(tmp_path / "run")])
    assert exit_info.value.code == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()
