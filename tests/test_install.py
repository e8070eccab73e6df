"""The wheel works outside the checkout (issue 12, point 6).

The wheel is built from a copy of the packaged files alone (pyproject.toml, README.md and the
four packages), installed without dependencies into a fresh virtual environment outside the
repository, and ``spinal-hw quantize``, ``verify --sim verilator`` and ``cosim`` (on the
shipped policy and sample) run from a working directory of their own: a config,
calibration, energy table, mapping, policy, recording or C++ harness the wheel does not
carry fails here, not in a user's environment.

The heavy dependencies (torch, Amaranth, Verilator, ...) are the project environment's,
neither copied nor downloaded: a ``.pth`` line names its site-packages. A plain path line does
not run that directory's own ``.pth`` files, so the project's editable install stays out, and
the test checks that ``spinal_hw`` is imported from the fresh environment.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from .conftest import ROOT

#: What the wheel is built from: the files pyproject.toml packages, and nothing else.
SOURCES = ("pyproject.toml", "README.md", "spinal_hw", "quantize", "sim", "neurovla_host")

#: Package data the tools read at run time (spinal_hw/paths.py, sim/compiled.py).
PACKAGE_DATA = (
    "spinal_hw/configs/compact.yaml", "spinal_hw/configs/neurovla_libero.yaml",
    "spinal_hw/configs/devices.yaml", "spinal_hw/configs/resources/calibration.json",
    "spinal_hw/configs/energy/xilinx7.yaml", "spinal_hw/configs/energy/ecp5.yaml",
    "spinal_hw/configs/energy/ice40.yaml",
    "spinal_hw/configs/mappings/neurovla_sim_pick_place.yaml",
    "spinal_hw/configs/mappings/spinal_arm7_pick_place.yaml",
    "spinal_hw/policies/compact.pt", "spinal_hw/data/sample/meta/info.json",
    "spinal_hw/data/sample/data/chunk-000/episode_000000.parquet",
    "sim/verilator_main.cpp", "sim/axi_main.cpp", "sim/socket_loop.h", "sim/lockstep_main.cpp",
    "sim/tests_cocotb/__init__.py",
    "spinal_hw/cli/__init__.py",
)
#: A checkpoint passed by path (the checkout's copy of the shipped policy).
POLICY = ROOT / "spinal_hw" / "policies" / "compact.pt"


def _run(argv, **kwargs) -> subprocess.CompletedProcess:
    done = subprocess.run([str(a) for a in argv], capture_output=True, text=True, **kwargs)
    assert done.returncode == 0, f"{argv} exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("wheel")
    src = d / "src"
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
          "--disable-pip-version-check", "-q", "-w", d / "dist", src])
    (built,) = (d / "dist").glob("spinal_hw-*.whl")
    return built


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """A fresh environment with the wheel installed, and the environment to run it in."""
    env_dir = tmp_path_factory.mktemp("venv") / "env"
    _run([sys.executable, "-m", "venv", "--without-pip", env_dir])
    python = env_dir / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps",
          "--disable-pip-version-check", "-q", wheel])
    purelib = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]
                   ).stdout.strip()
    Path(purelib, "project_dependencies.pth").write_text(
        sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "SPINAL_SIM_CACHE", "SPINAL_GEN_CACHE")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["SPINAL_HW_CACHE"] = str(env_dir.parent / "cache")
    return env_dir, env


def test_the_wheel_carries_the_package_data(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
    missing = [name for name in PACKAGE_DATA if name not in names]
    assert not missing, f"{wheel.name} lacks {missing}"
    assert not any(name.startswith(("tests/", "bench/", "configs/")) for name in names)


def test_the_installed_tool_quantizes_verifies_and_cosimulates(venv, tmp_path):
    env_dir, env = venv
    work = tmp_path / "work"
    work.mkdir()
    where = _run([env_dir / "bin" / "python", "-c",
                  "import spinal_hw, spinal_hw.paths as p; print(spinal_hw.__file__); "
                  "print(p.CONFIGS)"], cwd=work, env=env).stdout.split()
    assert all(Path(w).resolve().is_relative_to(env_dir.resolve()) for w in where), where

    tool = env_dir / "bin" / "spinal-hw"
    _run([tool, "quantize", POLICY, "--config", "compact", "-o", "art"], cwd=work, env=env)
    assert (work / "art" / "manifest.json").is_file()

    verified = json.loads(_run([tool, "verify", "--artifact", "art", "--sim", "verilator",
                                "--vectors", 5, "--json"], cwd=work, env=env).stdout)
    assert verified["bit_exact"] and verified["cycle_model_exact"]
    assert verified["vectors"] == 5

    # without --policy and --dataset: the shipped policy on the shipped sample
    summary = json.loads(_run([tool, "cosim", "--episodes", 0, "--max-steps", 20,
                               "--out", "cosim", "--json"], cwd=work, env=env).stdout)
    for key in ("policy", "dataset"):
        assert Path(summary[key]).resolve().is_relative_to(env_dir.resolve()), summary[key]
    assert summary["backend"] == "verilator"
    assert summary["steps"] == 20 and summary["bit_exact_steps"] == 20
    assert (work / "cosim" / "summary.json").is_file()
    # the caches went where $SPINAL_HW_CACHE says, not into the working directory
    assert (Path(env["SPINAL_HW_CACHE"]) / "sim").is_dir()
    assert sorted(p.name for p in work.iterdir()) == ["art", "cosim"]
