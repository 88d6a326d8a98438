"""``python -m deploy COMMAND``: the controller on a robot, the simulated robot, the fault proxy, the
flight-log plots and the loop benchmark.

* ``run``: the RF-MPC stack behind the wire (:mod:`deploy.controller_loop`), talking to a robot
  (or ``sim-robot``) at ``--robot``; damping until ``--arm`` arms it after its first states check
  out, then a ramp to the stand and the task. Ctrl-C presses the e-stop: damping for 0.1 s, then
  exit. Writes ``report.json`` (and ``flight.mcap``) under ``--log``.
* ``sim-robot``: Panther in PyBullet behind the wire (:mod:`deploy.robot_server`); ``--fault``
  adds robot faults and link faults on its socket. Writes ``metrics.json``, ``trace.npz`` (the
  ground truth) and ``commands.npz`` (simulated time and mode of each CMD frame accepted).
* ``inject``: a UDP proxy between the two that applies link faults (:mod:`deploy.proxy`).
* ``plot``: the usual plots of a flight log. ``bench-loop``: the loop's timing histogram.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import math
import os
import signal
import sys
from pathlib import Path

from deploy.faults import LINK_KINDS, FaultSpecError, parse_fault
from deploy.tasks import TASKS
from deploy.transport import AddressError, parse_address


def _address(text: str, allow_zero: bool = False) -> tuple[str, int]:
    try:
        return parse_address(text, allow_port_zero=allow_zero)
    except AddressError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _fault(text: str):
    try:
        return parse_fault(text)
    except FaultSpecError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m deploy", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="the controller, talking to a robot over UDP")
    run.add_argument("--robot", type=_address, required=True, help="the robot's address, udp://HOST:PORT")
    run.add_argument("--bind", type=lambda t: _address(t, True), default=("0.0.0.0", 0),
                     help="where to receive STATE frames, HOST:PORT (default: any port)")  # fmt: skip
    run.add_argument("--task", choices=TASKS, default="stand")
    run.add_argument("--speed", type=float, default=0.5, help="forward speed of trot and bound [m/s]")
    run.add_argument("--policy", default="baseline", help="baseline (the task's pure RF-MPC) or PATH.onnx")
    run.add_argument("--decision-s", type=_positive, default=0.04, help="the policy's decision period [s]")
    run.add_argument("--seconds", type=_positive, default=10.0)
    run.add_argument("--arm", action="store_true", help="arm after the first states check out")
    run.add_argument("--rate-hz", type=_positive, default=500.0, help="CMD rate and stack servo rate [Hz]")
    run.add_argument("--safety", help="SafetyConfig as a JSON file (keys: SafetyConfig's fields), or "
                     "loopback-sim: the loose limits for a simulated robot on this machine")  # fmt: skip
    run.add_argument(
        "--friction", type=Path, help="friction calibration as JSON (c1_nm, c2, omega_threshold_radps)"
    )
    run.add_argument("--session", type=int, help="session id (u32; default random)")
    run.add_argument(
        "--lockstep", action="store_true", help="tick on each STATE frame (with sim-robot --lockstep)"
    )
    run.add_argument("--fifo", type=int, metavar="PRIORITY", help="SCHED_FIFO at this priority")
    run.add_argument("--cpu", type=int, help="pin to this CPU")
    run.add_argument("--mlockall", action="store_true")
    run.add_argument("--gc-freeze", action="store_true", help="gc.freeze() before the loop")
    run.add_argument("--log", type=Path, help="folder for report.json and flight.mcap")

    sim = commands.add_parser("sim-robot", help="the simulated robot behind the wire")
    sim.add_argument(
        "--bind", type=lambda t: _address(t, True), required=True, help="HOST:PORT to receive CMD on"
    )
    sim.add_argument("--controller", type=_address, required=True, help="the controller's HOST:PORT")
    sim.add_argument("--lockstep", action="store_true")
    sim.add_argument("--seconds", type=_positive, default=10.0, help="simulated time after the first CMD [s]")
    sim.add_argument("--state-hz", type=_positive, default=500.0, help="STATE rate (divides 1000) [Hz]")
    sim.add_argument("--fault", type=_fault, action="append", default=[],
                     help="KIND[,KEY=VALUE...], repeatable (see deploy.faults)")  # fmt: skip
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument(
        "--vx", type=float, default=0.5, help="the commanded speed, for the velocity error [m/s]"
    )
    sim.add_argument("--watchdog-ms", type=_positive, default=12.0, help="the drivers' command watchdog [ms]")
    sim.add_argument("--wait", type=_positive, default=120.0, help="longest wait for the controller [s]")
    sim.add_argument("--out", type=Path, required=True)

    proxy = commands.add_parser("inject", help="a UDP proxy applying link faults")
    proxy.add_argument("--controller", type=_address, required=True, help="the controller's HOST:PORT")
    proxy.add_argument("--robot", type=_address, required=True, help="the robot's HOST:PORT")
    proxy.add_argument("--bind-controller-side", type=_address, required=True,
                       help="HOST:PORT the controller sends to (its --robot)")  # fmt: skip
    proxy.add_argument("--bind-robot-side", type=_address, required=True,
                       help="HOST:PORT the robot sends to (its --controller)")  # fmt: skip
    proxy.add_argument("--fault", type=_fault, action="append", default=[])
    proxy.add_argument("--seed", type=int, default=0)
    proxy.add_argument("--seconds", type=_positive, default=60.0)
    proxy.add_argument("--out", type=Path, help="folder for counters.json")

    plot = commands.add_parser("plot", help="plots of a flight log")
    plot.add_argument("log", type=Path, help="a flight.mcap")
    plot.add_argument("--out", type=Path, required=True)

    bench = commands.add_parser("bench-loop", help="the control loop's timing histogram")
    bench.add_argument("--seconds", type=_positive, default=60.0, help="per configuration [s]")
    bench.add_argument("--rate-hz", type=_positive, default=500.0)
    bench.add_argument("--out", type=Path, help="folder for bench_loop.json")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            return _run(args, parser)
        if args.command == "sim-robot":
            return _sim_robot(args, parser)
        if args.command == "inject":
            from deploy.proxy import run_proxy

            counters = run_proxy(args.controller, args.robot, args.bind_controller_side, args.bind_robot_side,
                                 args.fault, args.seed, args.seconds)  # fmt: skip
            _write(args.out, "counters.json", counters)
            print(json.dumps(counters, indent=1))
            return 0
        if args.command == "plot":
            from deploy.plot import plot_log

            if not args.log.is_file():
                parser.error(f"no such log file: {args.log}")
            for path in plot_log(args.log, args.out):
                print(path)
            return 0
        from deploy.bench_loop import bench_loop

        bench_loop(args.seconds, 1.0 / args.rate_hz, args.out)
        return 0
    except OSError as error:  # a port in use, a folder that cannot be written
        print(f"error: {error}", file=sys.stderr)
        return 1


def _write(folder: Path | None, name: str, data: dict) -> None:
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(json.dumps(data, indent=1, default=str) + "\n")


def _load_json(path: Path, parser, what: str):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        parser.error(f"cannot read {what} {path}: {error}")


def _safety_mapping(args, parser) -> dict:
    """``--safety``'s mapping: the JSON file's, or :data:`deploy.supervisor.LOOPBACK_SIM_LIMITS`,
    refused unless the robot is on a loopback address (a simulated robot on this machine)."""
    if args.safety != "loopback-sim":
        return _load_json(Path(args.safety), parser, "--safety")
    from deploy.supervisor import LOOPBACK_SIM_LIMITS

    host = args.robot[0]
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if not loopback:
        parser.error(f"--safety loopback-sim is for a simulated robot on this machine, not {host}")
    return dict(LOOPBACK_SIM_LIMITS)


def _run(args, parser) -> int:
    from deploy.calibration import CalibrationError, FrictionModel
    from deploy.clock import apply_realtime, summary
    from deploy.controller_loop import ControllerLoopSettings, run_controller
    from deploy.runtime import ControllerRuntime
    from deploy.supervisor import SafetyConfig, SafetyConfigError, SafetySupervisor
    from deploy.tasks import task_config
    from deploy.transport import UdpEndpoint
    from rfmpc.errors import ConfigError
    from rfmpc.stack import LocomotionStack
    from rfmpc.warmup import standing_measurement

    policy = None
    if args.policy != "baseline":
        from deploy.policy import OnnxPolicy, PolicyDriver, PolicyError

        try:
            onnx = OnnxPolicy(args.policy)
        except PolicyError as error:
            parser.error(f"--policy: {error}")
        if onnx.task not in (None, args.task):
            parser.error(f"--policy was trained on the task {onnx.task!r}, not {args.task!r}")
        policy = PolicyDriver(onnx, (args.speed, 0.0, 0.0), args.decision_s)
    try:
        safety = SafetyConfig.from_mapping(_safety_mapping(args, parser)) if args.safety else SafetyConfig()
        friction = (
            FrictionModel.from_mapping(_load_json(args.friction, parser, "--friction"))
            if args.friction
            else None
        )
        budget = None if args.lockstep else safety.mpc_budget_s  # lockstep: simulated time, no deadline
        stack = LocomotionStack.from_config(task_config(args.task, args.speed, 1.0 / args.rate_hz, budget))
    except (SafetyConfigError, CalibrationError, ConfigError) as error:
        parser.error(str(error))
    deadline = None if args.lockstep else safety.step_deadline_s
    if deadline is not None and deadline >= 1.0 / args.rate_hz:
        parser.error(f"--rate-hz: the safety config's step_deadline_s ({deadline:g} s) must be shorter "
                     f"than the control period ({1.0 / args.rate_hz:g} s)")  # fmt: skip
    session = int.from_bytes(os.urandom(4), "little") if args.session is None else args.session
    if not 0 <= session < 1 << 32:
        parser.error(f"--session must be a u32, got {session}")
    for k in range(8):  # compile (or load from numba's cache) before the loop; reset when it starts
        stack.step(standing_measurement(k * stack.config.servo_dt_s)) if k else stack.reset(
            standing_measurement(0.0)
        )
    supervisor = SafetySupervisor(safety, standing_measurement(0.0).q)
    runtime = ControllerRuntime(stack, supervisor, session, friction=friction, policy=policy)
    settings = ControllerLoopSettings(period_s=1.0 / args.rate_hz, seconds=args.seconds, arm=args.arm,
                                      lockstep=args.lockstep, step_deadline_s=deadline)  # fmt: skip
    log = None
    if args.log is not None:
        from deploy.log import FlightLog

        log = FlightLog(args.log / "flight.mcap", lossless=args.lockstep)
    stop = _EstopOnSignal(supervisor, round(0.1 * args.rate_hz))
    realtime = apply_realtime(args.fifo, args.cpu, args.mlockall, args.gc_freeze)
    with UdpEndpoint(args.bind, args.robot) as endpoint:
        print(f"controller session {session:#010x} on {endpoint.address[0]}:{endpoint.address[1]}, "
              f"robot {args.robot[0]}:{args.robot[1]}", flush=True)  # fmt: skip
        report = run_controller(runtime, endpoint, settings, log=log, should_stop=stop,
                                announce=lambda line: print(line, flush=True))  # fmt: skip
    if log is not None:
        log.close()
    period_ns = round(1e9 / args.rate_hz)
    result = {
        "session": session, "task": args.task, "ticks": report.ticks, "armed_at_s": report.armed_at_s,
        "arm_refusal": report.arm_refusal, "mode": supervisor.mode.name, "faults": repr(supervisor.faults),
        "state_frames": runtime.decoder.counters, "runtime": dict(runtime.counters),
        "gate": dict(supervisor.counters), "peaks_ms": supervisor.peaks_ms(),
        "realtime": realtime, "skipped": report.skipped_deadlines,
        "overdue_frames": report.overdue_frames, "deadline_errors": report.deadline_errors,
        "overdue_delay": summary(report.overdue_delay_ns),
        "period_error": summary(report.period_error_ns, period_ns), "compute": summary(report.compute_ns),
        "stages": {name: summary(values) for name, values in report.stage_ns.items()},
        "round_trip": summary([1e9 * rtt for rtt in runtime.round_trips_s]),
        "log_dropped": 0 if log is None else log.dropped,
        "policy": None if policy is None else policy.counters,
    }  # fmt: skip
    _write(args.log, "report.json", result)
    keys = ("ticks", "armed_at_s", "arm_refusal", "mode", "faults")
    print(json.dumps({k: result[k] for k in keys} if args.log else result, default=str))
    return 0 if report.arm_refusal is None else 2


class _EstopOnSignal:
    """SIGINT or SIGTERM presses the e-stop; the loop stops ``ticks`` ticks later (damping sent)."""

    def __init__(self, supervisor, ticks: int) -> None:
        self.supervisor, self.ticks, self.left = supervisor, ticks, None
        signal.signal(signal.SIGINT, self._press)
        signal.signal(signal.SIGTERM, self._press)

    def _press(self, *_) -> None:
        self.supervisor.press_estop()
        if self.left is None:
            self.left = self.ticks

    def __call__(self) -> bool:
        if self.left is None:
            return False
        self.left -= 1
        return self.left < 0


def _sim_robot(args, parser) -> int:
    import numpy as np

    from deploy.faults import LinkFaultInjector
    from deploy.robot_server import ServerSettings, metrics, serve
    from deploy.sim_robot import SimRobot
    from deploy.transport import UdpEndpoint

    every = 1000.0 / args.state_hz
    if abs(every - round(every)) > 1e-9:
        parser.error(f"--state-hz must divide the 1000 Hz physics rate, got {args.state_hz}")
    link = [f for f in args.fault if f.kind in LINK_KINDS]
    settings = ServerSettings(seconds=args.seconds, state_every=round(every), lockstep=args.lockstep,
                              wait_s=args.wait, vx_mps=args.vx)  # fmt: skip
    from deploy.sim_robot import FirmwareConfig

    robot = SimRobot(
        FirmwareConfig(watchdog_s=1e-3 * args.watchdog_ms), seed=args.seed, faults=tuple(args.fault)
    )
    stop = _StopOnSignal()
    try:
        robot.reset()
        with UdpEndpoint(args.bind, args.controller) as endpoint:
            print(f"sim-robot on {endpoint.address[0]}:{endpoint.address[1]}", flush=True)
            injector = LinkFaultInjector(link, args.seed) if link else None
            record = serve(robot, endpoint, settings, injector, should_stop=stop)
        robot_faults = [f.at_s for f in args.fault if f.kind not in LINK_KINDS]
        result = metrics(robot, record, settings, min(robot_faults) if robot_faults else None)
        result["frames"]["received"] = endpoint.counters["received"]  # datagrams, before any link fault
        if injector is not None:
            result["injected"] = dict(injector.counters)
        _write(args.out, "metrics.json", result)
        np.savez_compressed(args.out / "trace.npz", trace=np.array(robot.trace).reshape(-1, 8))
        commands = np.array(record.commands, dtype=float).reshape(-1, 2)
        np.savez_compressed(args.out / "commands.npz", t=commands[:, 0], mode=commands[:, 1].astype(np.uint8))
    finally:
        robot.close()
    print(json.dumps({k: result[k] for k in ("survived", "mean_vel_error_mps", "damp_frames", "seconds")}))
    return 0 if record.started_wall_s is not None else 2


class _StopOnSignal:
    def __init__(self) -> None:
        self.stopped = False
        signal.signal(signal.SIGINT, self._stop)
        signal.signal(signal.SIGTERM, self._stop)

    def _stop(self, *_) -> None:
        self.stopped = True

    def __call__(self) -> bool:
        return self.stopped
