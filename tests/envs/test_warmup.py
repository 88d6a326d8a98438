"""``python -m envs.warmup`` compiles what the environments run: checked in a fresh process."""

import subprocess
import sys

KERNELS = {
    "rfmpc.qp_kernels": ["operating_point_update"],
    "rfmpc.srb_kernels": ["held_step", "held_span", "joint_angles"],
    "rfmpc.leg_kernels": ["feet_world", "leg_torques", "complementary_filter", "knee_momentum_residual"],
    "rfmpc.servo_kernels": ["servo_step", "servo_front", "servo_back"],
    "rfmpc.tick_kernels": ["periodic_tick"],
}

SCRIPT = f"""
import importlib
from envs.warmup import main
main([])
kernels = {KERNELS!r}
missing = [f"{{module}}.{{name}}" for module, names in kernels.items() for name in names
           if not getattr(importlib.import_module(module), name).signatures]
print("missing:", missing)
"""


def test_the_warm_up_runs_every_kernel_entry_point_of_both_backends():
    """In a process that did nothing else, each entry point has a compiled (or cache-loaded) signature."""
    result = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "compiled kernels ready in" in result.stdout
    assert "missing: []" in result.stdout, result.stdout
