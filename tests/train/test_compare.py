"""``python -m train.compare``: episode-by-episode figures, the both-survived cost of transport, and
runs of other draws refused."""

from __future__ import annotations

import json

import pytest

from train.compare import compare, main


def _run(policy, survived, cot, task="speed-sweep", seed=10000):
    episodes = [
        {"survived": s, "cost_of_transport": c, "mean_vel_error_mps": 0.05} for s, c in zip(survived, cot)
    ]
    return {"task": task, "seed": seed, "episodes": len(episodes), "backend": "pybullet", "policy": policy,
            "per_episode": episodes}  # fmt: skip


def test_the_cost_of_transport_is_compared_on_the_episodes_both_survived():
    reference = _run("baseline", [True, True, False, False], [0.4, 0.2, 0.9, 0.9])
    run = _run("policy", [True, False, True, True], [0.3, 0.1, 0.5, 0.7])
    c = compare(reference, run)
    assert c["survival"] == 0.75 and c["survival_gain"] == pytest.approx(0.25)
    assert (c["only_this_survived"], c["only_reference_survived"], c["both_survived"]) == (2, 1, 1)
    assert c["cot_both_reference"] == pytest.approx(0.4) and c["cot_both"] == pytest.approx(0.3)
    assert c["cot_both_change"] == pytest.approx(-0.25)
    assert c["cost_of_transport"] == pytest.approx(0.5)  # over its own survivors


def test_the_command_prints_a_table_writes_json_and_refuses_other_draws(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text(json.dumps(_run("baseline", [True, False], [0.3, 0.5])))
    (tmp_path / "b.json").write_text(json.dumps(_run("policy", [True, True], [0.2, 0.4])))
    (tmp_path / "c.json").write_text(json.dumps(_run("policy", [True, True], [0.2, 0.4], seed=3)))
    assert main([str(tmp_path / "a"), str(tmp_path / "b.json"), "--json", str(tmp_path / "out.json")]) == 0
    out = capsys.readouterr().out
    assert "reference baseline" in out and "-33.3%" in out
    assert json.loads((tmp_path / "out.json").read_text())[0]["only_this_survived"] == 1
    a = str(tmp_path / "a")
    for argv in ([a, str(tmp_path / "c.json")], [a, str(tmp_path / "nope")], [a]):
        with pytest.raises(SystemExit) as error:
            main(argv)
        assert error.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err and "\n" not in err
