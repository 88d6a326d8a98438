"""Packaging: what a normal install gets, and the console scripts.

- The wheel built from this tree carries the non-Python files the packages read at run time (the
  URDF that PyBullet loads, the cached twist-jump optimisation) and declares the console scripts.
  It is built from a copy of the tree in a temporary directory, so that no ``build/`` or
  ``*.egg-info`` is written into the working tree and no stale ``build/lib`` leaks into the wheel.
- Each console script of the installed (editable) project runs from a folder that holds the user's
  own ``train.py``, ``envs/`` and other modules named like ours, which shadow ``python -m train...``
  there: the scripts must import the installed packages, not these.
- The installed distribution's metadata (what ``pip show rfmpc`` prints) is complete.
"""

from __future__ import annotations

import configparser
import json
import os
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rfmpc", "envs", "policies", "train", "deploy", "experiments")
CONSOLE_SCRIPTS = {
    "rfmpc-evaluate": "train.evaluate:main",
    "rfmpc-train": "train.ppo:main",
    "rfmpc-experiments": "experiments.__main__:main",
    "rfmpc-bench": "rfmpc.bench:main",
}
SCRIPTS_DIR = Path(sys.executable).parent
REINSTALL = 'reinstall with the README\'s command: pip install -c constraints.txt -e ".[dev]"'
# Files under the package folders that are neither shipped nor expected to be.
NOT_PACKAGE_DATA_SUFFIXES = (".py", ".pyc", ".pyo")


def _package_files(root: Path) -> set[str]:
    """Wheel-style paths of the non-Python files under the package folders of ``root``."""
    found = set()
    for package in PACKAGES:
        for path in (root / package).rglob("*"):
            if (
                path.is_file()
                and "__pycache__" not in path.parts
                and path.suffix not in NOT_PACKAGE_DATA_SUFFIXES
            ):
                found.add(path.relative_to(root).as_posix())
    return found


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> zipfile.ZipFile:
    """The wheel of this tree, built with ``pip wheel --no-deps`` from a clean copy."""
    tmp = tmp_path_factory.mktemp("wheel")
    source = tmp / "source"
    shutil.copytree(
        REPO_ROOT,
        source,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "venv", "build", "dist", "runs", "*.egg-info", "__pycache__", ".*_cache"
        ),
    )
    wheelhouse = tmp / "wheelhouse"
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(wheelhouse), str(source)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    (path,) = wheelhouse.glob("rfmpc-*.whl")
    with zipfile.ZipFile(path) as archive:
        yield archive


def _dist_info(archive: zipfile.ZipFile) -> str:
    (name,) = {n.split("/")[0] for n in archive.namelist() if n.split("/")[0].endswith(".dist-info")}
    return name


def test_wheel_ships_the_package_data(wheel: zipfile.ZipFile) -> None:
    names = set(wheel.namelist())
    assert "envs/assets/panther.urdf" in names
    assert "envs/assets/README.md" in names
    data = sorted(
        p.relative_to(REPO_ROOT).as_posix() for p in (REPO_ROOT / "experiments" / "data").glob("*.json")
    )
    assert data, "experiments/data holds no JSON file"
    assert set(data) <= names
    # Every non-Python file under the package folders (a new mesh, a new cache) is shipped too.
    missing = _package_files(REPO_ROOT) - names
    assert not missing, f"not in the wheel (add them to setup.cfg [options.package_data]): {sorted(missing)}"
    # The shipped URDF is the tree's, byte for byte.
    assert wheel.read("envs/assets/panther.urdf") == (REPO_ROOT / "envs/assets/panther.urdf").read_bytes()


def test_wheel_holds_only_the_six_packages(wheel: zipfile.ZipFile) -> None:
    top_level = {n.split("/")[0] for n in wheel.namelist()} - {_dist_info(wheel)}
    assert top_level == set(PACKAGES)


def test_wheel_declares_the_console_scripts_and_license(wheel: zipfile.ZipFile) -> None:
    dist_info = _dist_info(wheel)
    entry_points = configparser.ConfigParser(delimiters=("=",))
    entry_points.optionxform = str  # keep the scripts' names as they are
    entry_points.read_string(wheel.read(f"{dist_info}/entry_points.txt").decode())
    assert dict(entry_points["console_scripts"]) == CONSOLE_SCRIPTS
    license_text = wheel.read(f"{dist_info}/licenses/LICENSE").decode()
    assert license_text.startswith("MIT License") and "2026 rfmpc developers" in license_text


@pytest.fixture
def decoy_dir(tmp_path: Path) -> Path:
    """A folder with the user's own ``train.py``, ``envs/`` etc., each raising when imported."""
    for relative in ("train.py", "envs/__init__.py", "experiments/__init__.py", "rfmpc.py", "policies.py"):
        path = tmp_path / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f'raise RuntimeError("decoy {relative} imported instead of the installed package")\n')
    return tmp_path


def _run_here(command: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # only what is installed, as for a user
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _script(name: str) -> Path:
    path = SCRIPTS_DIR / name
    assert path.exists(), f"console script {name} is not installed next to {sys.executable}; {REINSTALL}"
    return path


def test_the_decoys_shadow_python_dash_m(decoy_dir: Path) -> None:
    """The decoy folder does what it is for: ``python -m train.evaluate`` there imports the decoy."""
    result = _run_here([sys.executable, "-m", "train.evaluate", "--help"], decoy_dir)
    assert result.returncode != 0 and "decoy train.py imported" in result.stderr


@pytest.mark.parametrize("name", sorted(CONSOLE_SCRIPTS))
def test_console_script_help_beside_decoys(name: str, decoy_dir: Path) -> None:
    result = _run_here([str(_script(name)), "--help"], decoy_dir)
    assert result.returncode == 0, f"{name} --help exited {result.returncode}:\n{result.stderr[-3000:]}"
    assert "decoy" not in result.stdout + result.stderr
    assert "usage" in (result.stdout + result.stderr).lower()


def test_rfmpc_evaluate_runs_beside_decoys(decoy_dir: Path) -> None:
    command = [str(_script("rfmpc-evaluate")), "--env", "Panther/Trot-v0", "--backend", "srb",
               "--seconds", "0.2", "--out", "tmp/run"]  # fmt: skip
    result = _run_here(command, decoy_dir)
    assert result.returncode == 0, f"rfmpc-evaluate exited {result.returncode}:\n{result.stderr[-3000:]}"
    metrics = json.loads((decoy_dir / "tmp" / "run" / "metrics.json").read_text())
    assert metrics["env"] == "Panther/Trot-v0" and metrics["backend"] == "srb"
    assert metrics["seconds_simulated"] > 0


def test_installed_metadata_is_complete() -> None:
    """What ``pip show rfmpc`` prints: home page and project URLs, author, license, requirements."""
    meta = metadata.metadata("rfmpc")
    assert meta["License"] == "MIT"
    assert "LICENSE" in (meta.get_all("License-File") or [])
    assert meta["Author"] == "rfmpc developers"
    assert meta["Maintainer"] == "rfmpc developers"
    assert meta["Requires-Python"] == ">=3.11"
    assert meta["Home-page"], "no Home-page"
    urls = dict(entry.split(", ", 1) for entry in meta.get_all("Project-URL") or [])
    assert {"Homepage", "Source", "Documentation"} <= set(urls), urls
    assert all(url.startswith("https://") for url in urls.values()), urls
    classifiers = set(meta.get_all("Classifier") or [])
    assert {
        "License :: OSI Approved :: MIT License",
        "Operating System :: OS Independent",
        "Intended Audience :: Science/Research",
        "Programming Language :: Python :: 3.11",
        "Programming Language :: Python :: 3.12",
    } <= classifiers
    assert meta["Keywords"]
    requirements = metadata.requires("rfmpc") or []
    assert any(r.startswith("numpy") for r in requirements)
    assert any("pybullet" in r and 'extra == "sim"' in r for r in requirements)
    assert metadata.entry_points(group="console_scripts").select(name="rfmpc-evaluate"), REINSTALL
