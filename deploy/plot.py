"""Plots of a flight log (:mod:`deploy.log`): joint angles, torques, the body estimate, the MPC's
forces and the supervisor's mode against time, one PNG each."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from deploy.log import read_log

LEGS = ("FL", "FR", "HL", "HR")


def _series(messages, key: str) -> tuple[np.ndarray, np.ndarray]:
    if not messages:
        return np.zeros(0), np.zeros((0, 0))
    t0 = messages[0][0]
    return np.array([(t - t0) * 1e-9 for t, _ in messages]), np.array([m[key] for _, m in messages])


def plot_log(log_path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the plots of ``log_path`` under ``out_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log, out = read_log(log_path), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = min((m[0][0] for m in log.values() if m), default=0)
    shift = lambda messages: [(t - start, m) for t, m in messages]  # noqa: E731 - one clock for all
    written = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    state, cmd = shift(log.get("/state", [])), shift(log.get("/cmd", []))
    t_s, q = _series(state, "q")
    t_c, tau = _series(cmd, "tau_ff")
    fig, axes = plt.subplots(4, 2, figsize=(11, 9), sharex=True)
    for leg in range(4):
        for j, name in enumerate(("abad", "hip", "knee")):
            if q.size:
                axes[leg, 0].plot(t_s, q[:, 3 * leg + j], label=f"{name} measured")
            if tau.size:
                axes[leg, 1].plot(t_c, tau[:, 3 * leg + j], label=name)
        axes[leg, 0].set_ylabel(f"{LEGS[leg]} q [rad]")
        axes[leg, 1].set_ylabel(f"{LEGS[leg]} tau_ff [N m]")
    axes[0, 0].legend(fontsize=7)
    axes[0, 1].legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    save(fig, "joints.png")

    t_e, v = _series(shift(log.get("/estimate", [])), "v_com_world")
    _, p = _series(shift(log.get("/estimate", [])), "p_com_world")
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    if v.size:
        axes[0].plot(t_e, v, label=["vx", "vy", "vz"])
        axes[1].plot(t_e, p[:, 2], label="z")
    axes[0].set_ylabel("estimated CoM velocity [m/s]")
    axes[1].set_ylabel("estimated CoM height [m]")
    axes[1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8)
    save(fig, "estimate.png")

    t_m, forces = _series(shift(log.get("/mpc", [])), "forces_world")
    fig, ax = plt.subplots(figsize=(9, 4))
    if forces.size:
        for leg in range(4):
            ax.plot(t_m, forces[:, 3 * leg + 2], label=f"{LEGS[leg]} fz")
    ax.set_ylabel("MPC normal force [N]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    save(fig, "mpc_forces.png")

    _, modes = _series(cmd, "mode")
    fig, ax = plt.subplots(figsize=(9, 3))
    if modes.size:
        ax.step(t_c, modes, where="post")
    ax.set_yticks([0, 1, 2], ["OFF", "DAMP", "ACTIVE"])
    ax.set_xlabel("t [s]")
    ax.set_title(
        ", ".join(
            f"{t * 1e-9:.2f} s {m['mode']} {m['faults']}" for t, m in shift(log.get("/supervisor", []))
        )[:200],
        fontsize=7,
    )
    save(fig, "modes.png")
    return written
