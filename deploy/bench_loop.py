"""``python -m deploy bench-loop``: the controller loop's timing against a free-running simulated
robot on loopback, with and without ``gc.freeze()`` and SCHED_FIFO.

Each configuration starts ``deploy sim-robot`` in its own process and runs the walking trot (armed,
0.5 m/s) in this one for ``seconds``, then prints the period error, the compute time per stage
and the deadline misses (period > 1.3 T) as a table, with the steps that ran past the step
deadline (:attr:`deploy.supervisor.SafetyConfig.step_deadline_s`, the deadline thread of
:mod:`deploy.controller_loop` on, as in ``deploy run``). SCHED_FIFO needs CAP_SYS_NICE; without it
that row says so.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from deploy.clock import apply_realtime, summary
from deploy.controller_loop import ControllerLoopSettings, run_controller
from deploy.runtime import ControllerRuntime
from deploy.supervisor import SafetyConfig, SafetySupervisor
from deploy.tasks import task_config
from deploy.transport import UdpEndpoint
from rfmpc.stack import LocomotionStack
from rfmpc.warmup import standing_measurement

CONFIGURATIONS = (
    ("plain", {}),
    ("gc.freeze", {"freeze_gc": True}),
    ("gc.freeze + SCHED_FIFO", {"freeze_gc": True, "fifo_priority": 50}),
)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one(seconds: float, period_s: float, realtime: dict, folder: Path) -> dict:
    robot_port, ctrl_port = _free_port(), _free_port()
    robot = subprocess.Popen(
        [sys.executable, "-m", "deploy", "sim-robot", "--bind", f"127.0.0.1:{robot_port}",
         "--controller", f"127.0.0.1:{ctrl_port}", "--seconds", str(seconds), "--out", str(folder)],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        stack = LocomotionStack.from_config(task_config("trot", 0.5, period_s, SafetyConfig().mpc_budget_s))
        stack.reset(standing_measurement(0.0))
        for k in range(1, 8):
            stack.step(standing_measurement(k * period_s))
        safety = SafetyConfig()
        runtime = ControllerRuntime(stack, SafetySupervisor(safety, standing_measurement(0.0).q), 1)
        got = apply_realtime(**realtime)
        with UdpEndpoint(("127.0.0.1", ctrl_port), ("127.0.0.1", robot_port)) as endpoint:
            settings = ControllerLoopSettings(period_s, seconds + 1.0, arm=True,
                                              step_deadline_s=safety.step_deadline_s)  # fmt: skip
            report = run_controller(runtime, endpoint, settings)
    finally:
        robot.wait(timeout=seconds + 60)
    if realtime.get("freeze_gc"):
        import gc

        gc.unfreeze()
    period_ns = round(period_s * 1e9)
    stages = {k: summary(v) for k, v in report.stage_ns.items()}
    stack = report.stage_ns["stack"]
    for name, mpc in (("stack, MPC ticks", True), ("stack, servo only", False)):
        stages[name] = summary([ns for ns, m in zip(stack, report.mpc_tick, strict=True) if ns and m == mpc])
    return {"realtime": got, "period_error": summary(report.period_error_ns, period_ns),
            "compute": summary(report.compute_ns), "faults": repr(runtime.supervisor.faults),
            "overdue_frames": report.overdue_frames, "late_steps": runtime.counters["late_steps"],
            "overdue_delay": summary(report.overdue_delay_ns), "stages": stages,
            "peaks_ms": runtime.supervisor.peaks_ms()}  # fmt: skip


def bench_loop(seconds: float, period_s: float, out_dir: Path | None = None) -> dict:
    """Run the configurations (see the module docstring), print the table; returns the figures."""
    results = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name, realtime in CONFIGURATIONS:
            results[name] = _one(seconds, period_s, realtime, Path(scratch) / name)
    print(f"control period {period_s * 1e3:g} ms, {seconds:g} s per row [us]")
    print(
        f"{'configuration':26s} {'what':20s} {'p50':>8s} {'p99':>8s} {'p99.9':>8s} {'max':>8s} {'misses':>7s}"
    )
    for name, r in results.items():
        rows = [("period error", r["period_error"]), ("compute", r["compute"])]
        rows += [(f"  {stage}", figures) for stage, figures in r["stages"].items()]
        rows.append(("held frame's delay", r["overdue_delay"]))
        for what, f in rows:
            if not f["n"]:
                continue
            print(f"{name:26s} {what:20s} {f['p50_us']:8.0f} {f['p99_us']:8.0f} {f['p99.9_us']:8.0f} "
                  f"{f['max_us']:8.0f} {f.get('misses', ''):>7}")  # fmt: skip
        late = f"steps past the deadline: {r['late_steps']} ({r['overdue_frames']} held frames)"
        print(f"{name:26s} settings: {r['realtime'] or 'none'}; {late}; faults at the end: {r['faults']}")
        peaks = ", ".join(f"{k.replace('_', ' ')} {v:.1f}" for k, v in r["peaks_ms"].items())
        print(f"{name:26s} largest while armed [ms]: {peaks}")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "bench_loop.json").write_text(json.dumps(results, indent=1) + "\n")
    return results
