"""RTL scratch directories: removed after a run or session that succeeded, kept (and named)
after one that failed or with keep_build; the content-keyed caches are not scratch."""

from __future__ import annotations

import tempfile

import numpy as np
import pytest

from quantize.artifact import save_artifact
from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from sim import runner
from sim.axi_backend import AxiSession
from sim.backends import rtl_result
from sim.session import RTLSession
from sim.verilog_backend import SCRATCH_PREFIX, run_verilog
from spinal_hw.cli import main
from spinal_hw.errors import SimulatorError

from .test_verilog_backend import random_artifact


@pytest.fixture()
def scratch_root(tmp_path, monkeypatch):
    """A private temporary root (tempfile caches $TMPDIR, so the cache is what is set)."""
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    return root


@pytest.fixture(scope="module")
def small():
    artifact, array = random_artifact(0)
    steps, d_in = artifact.config.network.timesteps, artifact.layers[0].n_in
    latents = synthetic_latents(3, steps, d_in, 11)
    xq, _ = GoldenModel(artifact).quantize_input(latents)
    return artifact, array, latents, xq


def _scratch(root):
    return sorted(p for p in root.iterdir() if p.name.startswith(SCRATCH_PREFIX))


def test_a_run_removes_its_scratch_unless_kept(scratch_root, small):
    artifact, array, latents, xq = small
    run = run_verilog(artifact, xq, "icarus", array=array, optimize=False)
    assert run.actions_int.shape[0] == 3
    assert list(scratch_root.iterdir()) == []
    result = rtl_result("icarus", artifact, latents, array, keep_build=True)
    assert np.array_equal(result.actions_int, run.actions_int)
    (kept,) = _scratch(scratch_root)
    assert (kept / "run-icarus" / "results.hex").is_file()


def test_a_failed_run_keeps_and_names_its_scratch(scratch_root, small, monkeypatch):
    artifact, array, _, xq = small

    def crash(*args, **kwargs):
        raise SimulatorError("icarus simulation ended without results")

    monkeypatch.setattr(runner, "simulate", crash)
    with pytest.raises(SimulatorError, match="without results") as err:
        run_verilog(artifact, xq, "icarus", array=array, optimize=False)
    (kept,) = _scratch(scratch_root)
    assert str(err.value).endswith(f"(scratch directory kept: {kept})")
    assert (kept / "rtl" / "spinal_tb.v").is_file()


def test_a_work_dir_is_never_removed(scratch_root, small, tmp_path):
    artifact, array, _, xq = small
    run_verilog(artifact, xq, "icarus", array=array, optimize=False, work_dir=tmp_path / "w")
    assert (tmp_path / "w" / "run-icarus" / "results.hex").is_file()
    assert list(scratch_root.iterdir()) == []


def test_a_session_removes_its_scratch_and_socket(scratch_root, small):
    artifact, array, _, xq = small
    with RTLSession(artifact, "icarus", capacity=4, array=array, optimize=False) as rtl:
        rtl.run(xq)
        sock_dir = rtl.link.socket_dir
        assert len(_scratch(scratch_root)) == 1
    assert list(scratch_root.iterdir()) == [] and not sock_dir.exists()
    with RTLSession(artifact, "icarus", capacity=4, array=array, optimize=False,
                    keep_build=True) as rtl:
        rtl.run(xq)
    assert len(_scratch(scratch_root)) == 1


def test_a_failed_session_keeps_and_names_its_scratch(scratch_root, small):
    artifact, array, _, xq = small
    rtl = RTLSession(artifact, "icarus", capacity=4, array=array, optimize=False)
    try:
        rtl.link.process.kill()
        with pytest.raises(SimulatorError, match="request 1") as err:
            rtl.run(xq)
    finally:
        rtl.close()
    (kept,) = _scratch(scratch_root)
    assert str(err.value).endswith(f"(scratch directory kept: {kept})")


def test_the_cli_run_leaves_no_scratch(scratch_root, small, tmp_path, capsys):
    artifact, _, latents, _ = small
    save_artifact(artifact, tmp_path / "art")
    np.save(tmp_path / "x.npy", latents)
    assert main(["run", "--artifact", str(tmp_path / "art"), "--backend", "icarus",
                 "--latents", str(tmp_path / "x.npy"), "-o", str(tmp_path / "r.npz")]) == 0
    capsys.readouterr()
    assert list(scratch_root.iterdir()) == []


def test_a_failed_axi_session_keeps_and_names_its_scratch(scratch_root, small):
    artifact, array, _, _ = small
    axi = AxiSession(artifact, array=array, optimize=False)
    try:
        axi.link.process.kill()
        with pytest.raises(SimulatorError, match="request 1") as err:
            axi.stats()
    finally:
        axi.close()
    (kept,) = [p for p in scratch_root.iterdir() if p.name.startswith("spinal-axi-")]
    assert str(err.value).endswith(f"(scratch directory kept: {kept})")
