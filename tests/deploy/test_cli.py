"""``python -m deploy``: sim-robot and run as two processes over loopback UDP in lockstep, the
flight log and its plots, and clear refusals of bad arguments."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from deploy.cli import main
from deploy.log import read_log
from deploy.supervisor import SafetyConfig


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sim_robot_and_run_trot_in_lockstep_as_two_processes_and_the_log_plots(tmp_path):
    robot, ctrl = free_port(), free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "deploy", "sim-robot", "--bind", f"127.0.0.1:{robot}", "--controller",
         f"127.0.0.1:{ctrl}", "--lockstep", "--seconds", "3.2", "--fault", "drop,p=0.01,dir=cmd",
         "--wait", "600", "--out", str(tmp_path / "robot")],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    run = subprocess.run(
        [sys.executable, "-m", "deploy", "run", "--robot", f"udp://127.0.0.1:{robot}",
         "--bind", f"127.0.0.1:{ctrl}", "--task", "trot", "--seconds", "4", "--arm", "--lockstep",
         "--session", "9", "--log", str(tmp_path / "ctrl")],
        capture_output=True, text=True, timeout=900,  # a fresh install compiles the kernels first
    )  # fmt: skip
    server.wait(timeout=120)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((tmp_path / "robot" / "metrics.json").read_text())
    report = json.loads((tmp_path / "ctrl" / "report.json").read_text())
    assert metrics["survived"] and report["armed_at_s"] is not None
    peaks = report["peaks_ms"]  # lockstep: simulated time, well inside the limits
    assert 0.0 <= peaks["state_age"] <= 1e3 * SafetyConfig().state_timeout_s
    assert 0.0 < peaks["round_trip"] <= 1e3 * SafetyConfig().latency_max_s
    # the robot's decoder counted as lost exactly the CMD frames its link dropped
    assert metrics["frames"]["lost"] == metrics["injected"]["drop:cmd"] > 0
    log = read_log(tmp_path / "ctrl" / "flight.mcap")
    assert len(log["/cmd"]) == report["ticks"] and len(log["/state"]) == report["state_frames"]["accepted"]
    assert {m["mode"] for _, m in log["/supervisor"]} >= {"DISARMED", "RAMPING", "ACTIVE"}
    assert log["/mpc"] and len(log["/estimate"]) == report["runtime"]["stack_steps"]
    assert main(["plot", str(tmp_path / "ctrl" / "flight.mcap"), "--out", str(tmp_path / "plots")]) == 0
    assert {p.name for p in (tmp_path / "plots").iterdir()} == {
        "joints.png",
        "estimate.png",
        "mpc_forces.png",
        "modes.png",
    }


@pytest.mark.parametrize(
    ("argv", "words"),
    [(["run", "--robot", "nowhere"], "HOST:PORT"),
     (["run", "--robot", "h:1", "--task", "jump"], "invalid choice"),
     (["run", "--robot", "h:1", "--seconds", "-1"], "> 0"),
     (["run", "--robot", "h:1", "--policy", "p.onnx"], "cannot load"),
     (["run", "--robot", "h:1", "--rate-hz", "1000"], "step_deadline_s"),
     (["run", "--robot", "10.0.0.2:9101", "--safety", "loopback-sim"], "simulated robot on this machine"),
     (["run", "--robot", "127.0.0.1:9101", "--safety", "nowhere.json"], "cannot read --safety"),
     (["sim-robot", "--bind", "h:1", "--controller", "h:2", "--out", "o", "--fault", "melt"], "unknown"),
     (["sim-robot", "--bind", "h:1", "--controller", "h:2", "--out", "o", "--state-hz", "300"], "divide")],
)  # fmt: skip
def test_bad_arguments_are_refused_with_a_clear_message(argv, words, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and words in capsys.readouterr().err


def test_a_paused_controller_is_damped_by_the_robots_watchdog_and_stays_damped(tmp_path):
    """A2, free-running: the controller process is stopped (SIGSTOP) for 0.3 s while it holds the
    stand. The robot's drivers damp after their watchdog; after SIGCONT the controller sees its own
    stall and sends no ACTIVE frame again: it needs a re-arm. The controller runs with the limits
    for a simulated robot on this machine (``--safety loopback-sim``: 0.1 s of state age and of
    loop period) and the robot's watchdog is 50 ms, so that a loaded CI machine's scheduling does
    not trip them first."""
    robot, ctrl = free_port(), free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "deploy", "sim-robot", "--bind", f"127.0.0.1:{robot}", "--controller",
         f"127.0.0.1:{ctrl}", "--seconds", "5", "--watchdog-ms", "50", "--wait", "600",
         "--out", str(tmp_path / "robot")],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    controller = subprocess.Popen(
        [sys.executable, "-m", "deploy", "run", "--robot", f"udp://127.0.0.1:{robot}", "--bind",
         f"127.0.0.1:{ctrl}", "--task", "stand", "--seconds", "7", "--arm", "--safety", "loopback-sim",
         "--log", str(tmp_path / "ctrl")],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert "controller session" in controller.stdout.readline()  # its loop starts now
    assert "armed at" in controller.stdout.readline()
    time.sleep(1.5)  # the 1 s ramp, then holding the stand
    os.kill(controller.pid, signal.SIGSTOP)
    time.sleep(0.3)
    os.kill(controller.pid, signal.SIGCONT)
    controller.communicate(timeout=60)
    server.wait(timeout=60)
    metrics = json.loads((tmp_path / "robot" / "metrics.json").read_text())
    report = json.loads((tmp_path / "ctrl" / "report.json").read_text())
    commands = np.load(tmp_path / "robot" / "commands.npz")
    modes = commands["mode"]
    active = np.flatnonzero(modes == 2)
    assert active.size > 250 and metrics["watchdog_damp_steps"] > 0
    first_damp_after = active[0] + np.argmax(modes[active[0] :] == 1)
    assert first_damp_after > active[0] and not (modes[first_damp_after:] == 2).any()
    assert report["mode"] == "DISARMED" and "LOOP_STALL" in report["faults"]
