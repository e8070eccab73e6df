"""``spinal-hw size``: the smallest passing design (checked by brute force on a small
network), the RTL confirmation of its cycles, and the binding constraint when nothing
passes (exit 2, nothing written)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from quantize.artifact import save_artifact
from spinal_hw import resources
from spinal_hw.cli import main
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.cycle_model import predict_cycles
from spinal_hw.params import HardwareParams

from .conftest import quantised

CLOCK_MHZ = 20.0


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("size")
    net = NetworkConfig(d_in=6, hidden=10, blocks=1, integrator=8, d_out=3, timesteps=2)
    _, artifact = quantised(net, 5)
    save_artifact(artifact, d / "art")
    cfg = d / "small.yaml"
    cfg.write_text(f"array:\n  columns: 4\n  clock_mhz: {CLOCK_MHZ}\n")
    return d, cfg, artifact


def brute_force(artifact, family="xilinx7"):
    """Worst-case latency and modelled LUTs of every column count, computed directly."""
    out = {}
    worst = np.array([[layer.n_in for layer in artifact.layers]])
    for c in range(1, max(q.n_out for q in artifact.layers) + 4):
        hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=c,
                                                                clock_mhz=CLOCK_MHZ))
        cycles = int(predict_cycles(hw, worst)[0])
        out[c] = (cycles / (CLOCK_MHZ * 1e3), resources.predict(hw, family)["total"]["lut"])
    return out


def size(capsys, d, cfg, *args):
    capsys.readouterr()
    code = main(["size", "--config", str(cfg), "--artifact", str(d / "art"), *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_size_picks_the_smallest_passing_design(small, capsys):
    d, cfg, artifact = small
    table = brute_force(artifact)
    latencies = sorted({lat for lat, _ in table.values()})
    budget = latencies[len(latencies) // 2]
    passing = {c: lut for c, (lat, lut) in table.items() if lat <= budget}
    best = min(passing.values())
    expected = min(c for c, lut in passing.items() if lut == best)
    assert 1 < len(passing) < len(table)
    code, out, _ = size(capsys, d, cfg, "--latency-budget-ms", budget, "--sim", "amaranth",
                        "--out", d / "run", "--json")
    assert code == 0
    result = json.loads(out)
    assert result["chosen"]["columns"] == expected
    assert result["chosen"]["latency_ms"] <= budget
    assert result["chosen"]["lut"] == pytest.approx(best)
    assert result["rtl_check"]["cycles_equal"] and result["rtl_check"]["sim"] == "amaranth"
    saved = json.loads((d / "run" / "size.json").read_text())
    assert saved["chosen"] == result["chosen"]
    assert {p["columns"] for p in saved["points"]} <= set(table)
    assert (d / "run" / "pareto.png").stat().st_size > 0


def test_a_spike_rate_needs_no_larger_array_than_the_worst_case(small, capsys):
    d, cfg, artifact = small
    table = brute_force(artifact)
    budget = sorted({lat for lat, _ in table.values()})[1]
    picks = []
    for extra in ([], ["--spike-rate", "0.1"]):
        code, _, _ = size(capsys, d, cfg, "--latency-budget-ms", budget, "--sim", "none",
                            "--out", d / f"rate{len(extra)}", "--json", *extra)
        assert code == 0
        picks.append(json.loads((d / f"rate{len(extra)}" / "size.json").read_text()))
    worst, rate = picks
    assert rate["chosen"]["lut"] <= worst["chosen"]["lut"]
    same = {p["columns"]: p for p in rate["points"]}[worst["chosen"]["columns"]]
    assert same["cycles"] < worst["chosen"]["cycles"]
    assert "spike rate 0.1" in rate["activity"] and "worst case" in worst["activity"]


def test_an_impossible_budget_names_the_binding_constraint(small, capsys):
    d, cfg, artifact = small
    fastest = min(lat for lat, _ in brute_force(artifact).values())
    code, out, err = size(capsys, d, cfg, "--latency-budget-ms", fastest / 2, "--sim", "none",
                          "--out", d / "none")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "no array meets" in err and ("compute:" in err or "memory bandwidth:" in err)
    assert "100.0% over the budget" in err
    assert not (d / "none").exists()


def test_a_device_too_small_is_reported_with_the_overshoot(small, capsys):
    d, cfg, artifact = small
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=1))
    dsp = resources.predict(hw, "ice40")["total"]["dsp"]
    assert dsp > 8, "the smallest design needs more multipliers than an iCE40UP5K has"
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 100, "--device", "iCE40UP5K",
                        "--sim", "none", "--out", d / "dev")
    assert code == 2 and "device capacity" in err and "dsp" in err and "iCE40UP5K" in err
    assert not (d / "dev").exists()


def test_bad_budget_and_device(small, capsys):
    d, cfg, _ = small
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 0, "--out", d / "x")
    assert code == 2 and "--latency-budget-ms must be > 0" in err
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 1, "--device", "XC9999",
                        "--out", d / "x")
    assert code == 2 and "unknown device 'XC9999'" in err
    assert not (d / "x").exists()


def test_candidates_cover_every_tiling():
    from spinal_hw.size import candidate_columns

    net = NetworkConfig(d_in=5, hidden=12, blocks=0, integrator=7, d_out=2, timesteps=2)
    _, artifact = quantised(net, 1)
    cands = candidate_columns(artifact)
    tilings = {tuple(-(-q.n_out // c) for q in artifact.layers) for c in range(1, 40)}
    assert len(cands) == len(tilings) and cands[0] == 1 and max(cands) == 12
    assert dataclasses.is_dataclass(artifact)
