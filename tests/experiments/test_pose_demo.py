import json

from experiments import pose_demo


def test_pose_demo_writes_metrics_and_plot_and_tracks_every_pose(tmp_path, capsys):
    pose_demo.main(["--out", str(tmp_path), "--hold", "0.6"])
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["qp_failures"] == 0
    assert metrics["poses"] == len(pose_demo.POSES)
    assert metrics["max_settled_orientation_error_rad"] < 0.01
    assert metrics["max_settled_height_error_m"] < 0.005
    assert (tmp_path / "pose_demo.png").stat().st_size > 10_000
    assert "metrics.json" in capsys.readouterr().out
