"""The verification library (sim/verify.py): the golden model against the RTL in an Amaranth
simulation, a broken readout counted element by element, the cycle check of ``size`` and the
comparison of two run results."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quantize.backends import run_backend
from quantize.golden import GoldenModel
from quantize.latents import synthetic_latents
from sim.results import RTLRun
from sim.verify import (
    compare_results,
    confirm_cycles,
    golden_vs_rtl,
    load_result,
    synthetic_words,
    verify,
)
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.errors import InputError, SpinalError

from .conftest import quantised

NET = NetworkConfig(d_in=5, hidden=7, blocks=1, integrator=3, d_out=2, timesteps=4)


@pytest.fixture(scope="module")
def artifact():
    return quantised(NET, 8)[1]


def test_synthetic_words_are_the_host_quantised_synthetic_latents(artifact):
    xq = synthetic_words(artifact, 3, 7)
    expect, _ = GoldenModel(artifact).quantize_input(synthetic_latents(3, 4, 5, 7))
    assert np.array_equal(xq, expect) and xq.shape == (3, 4, 5)


def test_the_rtl_agrees_with_the_golden_and_cycle_models(artifact):
    out = verify(artifact, "amaranth", vectors=3, seed=1, array=ArrayConfig(columns=3))
    assert out["vectors"] == 3 and out["bit_exact"] and out["counters_exact"]
    assert out["cycle_model_exact"] and out["mismatches"] == 0
    assert out["cycles_min"] > 0 and out["energy"]["inferences"] == 3
    assert out["resources_source"] == "model"


def test_a_wrong_readout_is_counted_element_by_element(artifact):
    check = golden_vs_rtl(artifact, "amaranth", synthetic_words(artifact, 2, 3))
    assert check.agreement()["bit_exact"]
    actions = check.rtl.actions_int.copy()
    actions[1, 2, 0] += 1
    counters = dict(check.rtl.counters, cycles=check.rtl.counters["cycles"] + [0, 1])
    broken = dataclasses.replace(check, rtl=RTLRun(actions, counters))
    agree = broken.agreement()
    assert (agree["action_mismatches"], agree["spike_count_mismatches"]) == (1, 0)
    assert not agree["bit_exact"] and not agree["cycle_model_exact"]
    assert not agree["counters_exact"]


def test_a_waveform_vector_outside_the_vectors_is_refused(artifact):
    with pytest.raises(SpinalError, match=r"--vector must be in \[0, 1\], not 2"):
        verify(artifact, "amaranth", vectors=2, waves="w.vcd", vector=2)


def test_a_waveform_never_replaces_a_file_that_is_not_one(artifact, tmp_path):
    """`--waves notes.txt` (or an input's file) is refused before the simulation; an earlier
    waveform is replaced."""
    from spinal_hw.errors import OutputError

    notes = tmp_path / "notes.vcd"
    notes.write_text("my notes\n")
    (tmp_path / "dir.vcd").mkdir()
    for target, message in ((notes, "exists and is not a waveform"),
                            (tmp_path / "dir.vcd", "is a directory")):
        with pytest.raises(OutputError, match=message):
            verify(artifact, "amaranth", vectors=1, waves=str(target))
    assert notes.read_text() == "my notes\n"
    waves = tmp_path / "w.vcd"
    for _ in range(2):
        assert verify(artifact, "amaranth", vectors=1, waves=str(waves))["bit_exact"]
    assert waves.read_text().lstrip().startswith("$")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.vcd", "notes.vcd", "w.vcd"]


def test_a_waveform_link_into_a_missing_folder_is_refused(artifact, tmp_path):
    """`--waves link` to /nonexistent/w.vcd: refused before the simulation, which would
    have made the link target's folders."""
    from spinal_hw.errors import OutputError

    missing = tmp_path / "nonexistent" / "deeper"
    link = tmp_path / "w.vcd"
    link.symlink_to(missing / "w.vcd")
    with pytest.raises(OutputError, match="whose folder does not exist"):
        verify(artifact, "amaranth", vectors=1, waves=str(link))
    assert not (tmp_path / "nonexistent").exists()


def test_an_interrupted_simulation_leaves_the_earlier_waveform(artifact, tmp_path,
                                                               monkeypatch):
    """Ctrl-C during `verify --waves w.vcd` left a partial waveform over the earlier one:
    the simulators wrote the path in place. They write a hidden sibling now, renamed onto
    the waveform once the simulation returned and removed when it did not."""
    from amaranth.sim import Simulator

    waves = tmp_path / "w.vcd"
    waves.write_text("$comment the earlier waveform $end\n")
    run = Simulator.run

    def interrupted(self):
        run(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(Simulator, "run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        verify(artifact, "amaranth", vectors=1, waves=str(waves))
    assert waves.read_text() == "$comment the earlier waveform $end\n"
    assert [p.name for p in tmp_path.iterdir()] == ["w.vcd"]
    monkeypatch.setattr(Simulator, "run", run)
    assert verify(artifact, "amaranth", vectors=1, waves=str(waves))["waves"] == str(waves)
    assert "$enddefinitions" in waves.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["w.vcd"]


def test_the_size_check_compares_rtl_and_model_cycles(artifact):
    check = confirm_cycles(artifact, "amaranth", ArrayConfig(columns=2), 2, 0)
    assert check["cycles_equal"] and check["vectors"] == 2
    assert check["rtl_cycles"] == check["model_cycles"]


def test_two_results_compare_element_by_element(artifact):
    x = synthetic_latents(2, 4, 5, 1)
    a = run_backend("golden", artifact, x).arrays()
    b = {**a, "actions_int": a["actions_int"].copy()}
    assert compare_results(a, b, "a", "b")["bit_exact"]
    b["actions_int"][1, 3, 1] += 2
    out = compare_results(a, b, "a", "b")
    assert (out["mismatches"], out["first_mismatch"]) == (1, [1, 3, 1])
    with pytest.raises(InputError, match=r"b: array 'spike_counts' has shape \[1, 2, 4\], but "
                                         r"a has \[2, 2, 4\]"):
        compare_results(a, {**a, "spike_counts": a["spike_counts"][:1]}, "a", "b")


def test_a_result_file_without_its_arrays_is_refused(tmp_path):
    path = tmp_path / "r.npz"
    np.savez(path, actions_int=np.zeros((1, 4, 2), np.int64))
    with pytest.raises(InputError, match=r"r\.npz: missing array 'spike_counts'"):
        load_result(str(path))


def test_a_result_file_is_checked_and_loaded_through_one_open_file(artifact, tmp_path, opened):
    path = tmp_path / "r.npz"
    x = synthetic_latents(2, artifact.config.network.timesteps, artifact.layers[0].n_in, 3)
    np.savez(path, **run_backend("golden", artifact, x).arrays())
    opened.clear()
    assert load_result(str(path))["actions_int"].shape[0] == 2
    assert opened.count(path) == 1


@pytest.mark.parametrize(("sim", "name"), [("verilator", "w.txt"), ("icarus", "w"),
                                           ("amaranth", "w.fst")])
def test_a_waveform_format_the_simulator_cannot_write_is_refused_first(artifact, tmp_path,
                                                                        monkeypatch, sim,
                                                                        name):
    """`verify --waves w.txt` simulated the vector, then stopped with an internal error (a
    ValueError of the runner, exit 3), keeping its scratch directory; Amaranth writes only
    VCD, so its `w.fst` was VCD text under an FST name. Both are refused before anything
    runs now, naming --waves."""
    import sim.verify as verify_module
    from spinal_hw.errors import OutputError

    def never(*args, **kwargs):
        raise AssertionError("simulated before --waves was checked")

    monkeypatch.setattr(verify_module, "golden_vs_rtl", never)
    with pytest.raises(OutputError, match=rf"--waves: .*{name}.*must end in \.vcd"):
        verify(artifact, sim, vectors=1, waves=str(tmp_path / name))
    assert list(tmp_path.iterdir()) == []
