"""The import contracts of pyproject.toml [tool.importlinter]: kept by this tree, broken by a bad import.

The violation cases run lint-imports on a copy of the six packages in a temporary directory, with
that directory first on PYTHONPATH so that grimp analyses the copy and not the installed (editable)
packages; the chains the output must name exist only in the copy.
"""

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rfmpc", "envs", "policies", "train", "deploy", "experiments")
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"


def _contract_names() -> dict[str, str]:
    config = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    return {c["id"]: c["name"] for c in config["tool"]["importlinter"]["contracts"]}


def _lint_imports(root: Path) -> subprocess.CompletedProcess:
    if not LINT_IMPORTS.exists():
        pytest.skip(f"lint-imports is not installed next to {sys.executable}")
    env = dict(os.environ)
    # lint-imports puts its working directory first on sys.path as well; PYTHONPATH makes sure.
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
    env["COLUMNS"] = "1000"  # no wrapping of contract names
    env["NO_COLOR"] = "1"
    env.pop("FORCE_COLOR", None)
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--no-logo"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def _ignore_non_python(directory: str, names: list[str]) -> list[str]:
    return [
        name
        for name in names
        if name == "__pycache__" or ((Path(directory) / name).is_file() and not name.endswith(".py"))
    ]


@pytest.fixture
def tree_copy(tmp_path: Path) -> Path:
    for package in PACKAGES:
        shutil.copytree(REPO_ROOT / package, tmp_path / package, ignore=_ignore_non_python)
    shutil.copy2(REPO_ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def _append(path: Path, lines: str) -> None:
    """Append ``lines`` to a module of the copy (creating it if need be)."""
    text = path.read_text() if path.exists() else ""
    path.write_text(text + ("\n" if text and not text.endswith("\n") else "") + lines + "\n")


def test_repository_keeps_its_import_contracts():
    result = _lint_imports(REPO_ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


@pytest.mark.parametrize(
    ("module", "imported", "contract_id"),
    [
        ("rfmpc.so3", "pybullet", "rfmpc-controller-only"),
        ("rfmpc.so3", "envs", "rfmpc-controller-only"),
        ("rfmpc.mpc", "casadi", "rfmpc-casadi-only-in-trajopt"),
        ("deploy.runtime", "envs", "deploy-robot-runtime"),
        ("deploy.runtime", "torch", "deploy-robot-runtime"),
        ("policies.export", "envs", "policies-not-envs-train"),
        ("envs.imu", "train", "envs-not-train"),
    ],
)
def test_violating_import_breaks_its_contract(tree_copy, module, imported, contract_id):
    _append(tree_copy / (module.replace(".", "/") + ".py"), f"import {imported}  # violation")
    result = _lint_imports(tree_copy)
    output = result.stdout + result.stderr
    assert result.returncode != 0, output
    assert f"{_contract_names()[contract_id]} BROKEN" in output, output
    assert f"{module} -> {imported}" in output, output  # a chain that exists only in the copy
    assert "0 broken" not in output, output


def test_deploy_sim_robot_may_use_envs_and_pybullet(tree_copy):
    _append(tree_copy / "deploy" / "sim_robot.py", "import pybullet\nimport envs.pybullet_sim")
    result = _lint_imports(tree_copy)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"{_contract_names()['deploy-robot-runtime']} KEPT" in result.stdout
