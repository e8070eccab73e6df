"""``spinal-hw size``: the smallest passing design (checked by brute force on a small
network), the RTL confirmation of its cycles, and the binding constraint when nothing
passes (exit 2, nothing written)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from quantize.artifact import save_artifact
from quantize.golden import Activity, GoldenModel
from quantize.latents import synthetic_latents
from spinal_hw import resources
from spinal_hw.cli import main
from spinal_hw.config import NEURON_SHARES, PE_KINDS, ArrayConfig, Config, NetworkConfig
from spinal_hw.cycle_model import expected_counters, predict_cycles
from spinal_hw.errors import InputError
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


def brute_force(artifact, family="xilinx7", active=None, nonzero=None, pes=PE_KINDS):
    """Latency and modelled LUTs of every column count, dataflow, neuron share and PE kind
    of ``pes`` (key ``(dataflow, columns, share, pe)``), computed directly (worst case unless
    the activity ``active[N, layers]``, ``nonzero[N, layers, T]``)."""
    out = {}
    if active is None:
        active = np.array([[layer.n_in for layer in artifact.layers]])
        T = artifact.config.network.timesteps
        nonzero = np.repeat(active[:, :, None], T, axis=2)
    widest = max(q.n_out for q in artifact.layers)
    for dataflow in ("broadcast", "row_parallel"):
        for share in NEURON_SHARES:
            for c in range(share, -(-(widest + 3) // share) * share + 1, share):
                for pe in pes:
                    hw = HardwareParams.from_artifact(artifact, ArrayConfig(
                        columns=c, clock_mhz=CLOCK_MHZ, dataflow=dataflow, neuron_share=share,
                        pe=pe))
                    cycles = int(predict_cycles(hw, active, nonzero).max())
                    out[dataflow, c, share, pe] = (cycles / (CLOCK_MHZ * 1e3),
                                                   resources.predict(hw, family)["total"]["lut"])
    return out


def key(point):
    return point["dataflow"], point["columns"], point["neuron_share"], point["pe"]


def smallest_passing(table, budget):
    passing = {k: lut for k, (lat, lut) in table.items() if lat <= budget}
    best = min(passing.values())
    return min((k for k, lut in passing.items() if lut == best),
               key=lambda k: table[k][0]), passing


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
    expected, passing = smallest_passing(table, budget)
    assert 1 < len(passing) < len(table)
    code, out, _ = size(capsys, d, cfg, "--latency-budget-ms", budget, "--sim", "amaranth",
                        "--out", d / "run", "--json")
    assert code == 0
    result = json.loads(out)
    assert key(result["chosen"]) == expected
    assert result["chosen"]["latency_ms"] <= budget
    assert result["chosen"]["lut"] == pytest.approx(table[expected][1])
    assert result["rtl_check"]["cycles_equal"] and result["rtl_check"]["sim"] == "amaranth"
    saved = json.loads((d / "run" / "size.json").read_text())
    assert saved["chosen"] == result["chosen"]
    assert {key(p) for p in saved["points"]} <= set(table)
    # Every neuron share and PE kind of the default search is among the points, each point
    # and the chosen one recording its PE kind (also in its array).
    assert {p["neuron_share"] for p in saved["points"]} == set(NEURON_SHARES)
    assert {p["pe"] for p in saved["points"]} == set(PE_KINDS)
    assert all(p["pe"] == p["array"]["pe"] for p in saved["points"])
    assert result["chosen"]["pe"] == expected[3] == result["chosen"]["array"]["pe"]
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
    same = {key(p): p for p in rate["points"]}[key(worst["chosen"])]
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


def test_a_budget_far_below_reach_says_how_many_times_over(small, capsys):
    """`--latency-budget-ms 1e-300` said the fastest design was "4569999...(300 digits)...%
    over the budget". Past 100 times the budget the ratio is given as such."""
    d, cfg, artifact = small
    fastest = min(lat for lat, _ in brute_force(artifact).values())
    code, out, err = size(capsys, d, cfg, "--latency-budget-ms", 1e-300, "--sim", "none",
                          "--out", d / "none")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.rstrip().endswith(f"it needs {fastest:.4g} ms, {fastest / 1e-300:.3g} times "
                                 "the budget"), err
    assert len(err) < 400 and not (d / "none").exists()


def test_a_device_too_small_is_reported_with_the_overshoot(small, capsys):
    d, cfg, artifact = small
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=1))
    dsp = resources.predict(hw, "ice40")["total"]["dsp"]
    assert dsp > 8, "the smallest design needs more multipliers than an iCE40UP5K has"
    # the part number in any case, reported as the device table spells it
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 100, "--device", "ice40up5k",
                        "--sim", "none", "--out", d / "dev")
    assert code == 2 and "device capacity" in err and "dsp" in err and "iCE40UP5K" in err
    assert not (d / "dev").exists()


@pytest.mark.parametrize("goal", [["--fastest"], ["--latency-budget-ms", 100]])
def test_a_device_too_small_names_the_design_nearest_to_fitting(small, capsys, goal):
    """On an iCE40UP5K (8 DSPs) no design fits: the refusal named "the smallest", the
    multiplying array of fewest LUTs (10 DSPs), though the DSPs bind and the bit-serial
    array of one column (no DSP in its PEs) comes nearer. It names the design least over
    on its worst resource now, and the DSPs as whole units beside the model's figure."""
    import math

    from spinal_hw import size as sizing
    from spinal_hw.estimate import device

    d, cfg, artifact = small
    dev = device("iCE40UP5K")
    config = Config(array=ArrayConfig(columns=4, clock_mhz=CLOCK_MHZ))
    points = sizing.search(artifact, config, 100.0, "ice40", None, Activity.worst(artifact),
                           weights="on-chip")["points"]
    for p in points:
        p["over"] = sizing.over_device(p, dev, "ice40")
    assert all(p["over"] for p in points), "nothing fits the device"
    fewest_luts = min(points, key=lambda p: p["lut"])

    def worst(p):
        return max(math.ceil(v["needed"]) / v["available"] for v in p["over"].values())

    nearest = min(points, key=lambda p: (worst(p), len(p["over"]), p["lut"]))
    assert fewest_luts["pe"] == "multiply" and nearest["pe"] == "bit_serial"
    assert set(nearest["over"]) == {"dsp"} and worst(nearest) < worst(fewest_luts)
    code, out, err = size(capsys, d, cfg, *goal, "--device", "iCE40UP5K", "--weights",
                          "on-chip", "--sim", "none", "--out", d / "near")
    assert code == 2 and out == "" and err.count("\n") == 1, err
    shape = (f"{nearest['columns']} columns, {nearest['neuron_share']} per neuron unit, "
             f"{nearest['dataflow']}, bit_serial PEs, weights on-chip")
    assert f"the nearest to fitting (the least overshoot on its worst resource) is {shape}: " \
        in err, err
    dsp = nearest["dsp"]
    assert dsp != math.ceil(dsp), "the model's DSPs are fractional"
    assert f"it needs dsp {math.ceil(dsp)} > 8 (model {dsp:g}, " in err, err
    assert "smallest" not in err and not (d / "near").exists()


def test_bad_budget_and_device(small, capsys):
    d, cfg, _ = small
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 0, "--out", d / "x")
    assert code == 2 and "--latency-budget-ms must be a finite number > 0" in err
    # inf passed the check and size.json held "budget_ms": Infinity, which is not JSON.
    for budget in ("inf", "nan"):
        code, _, err = size(capsys, d, cfg, "--latency-budget-ms", budget, "--sim", "none",
                            "--out", d / "x")
        assert code == 2 and "--latency-budget-ms must be a finite number > 0" in err, err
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


def test_at_golden_activity_the_search_weighs_the_row_parallel_banks(small, capsys):
    """On sparse activity the row-parallel dataflow issues fewer rows; the search compares
    both dataflows and picks what brute force over both picks."""
    from quantize.golden import GoldenModel
    from quantize.latents import synthetic_latents

    d, cfg, artifact = small
    latents = synthetic_latents(8, artifact.config.network.timesteps,
                                artifact.layers[0].n_in, 3)
    np.save(d / "latents.npy", latents)
    golden = GoldenModel(artifact)
    ref = golden(golden.quantize_input(latents)[0])
    active = np.stack([r.active_inputs for r in ref.layers], axis=1)
    nonzero = np.stack([r.nonzero_inputs for r in ref.layers], axis=1)
    table = brute_force(artifact, active=active, nonzero=nonzero)
    faster = [k for k in table if k[0] == "row_parallel"
              and table[k][0] < table[("broadcast", *k[1:])][0]]
    assert faster, "the row-parallel banks must save cycles at this activity"
    budget = sorted({lat for lat, _ in table.values()})[2]
    expected, _ = smallest_passing(table, budget)
    code, out, _ = size(capsys, d, cfg, "--latency-budget-ms", budget, "--sim", "none",
                        "--activity", d / "latents.npy", "--out", d / "golden", "--json")
    assert code == 0
    chosen = json.loads(out)["chosen"]
    assert key(chosen) == expected
    code, out, _ = size(capsys, d, cfg, "--latency-budget-ms", 100, "--sim", "none",
                        "--dataflow", "row_parallel", "--out", d / "rp", "--json")
    assert code == 0 and json.loads(out)["chosen"]["dataflow"] == "row_parallel"


def test_weights_beyond_the_device_block_ram_stream_through_the_external_port(small,
                                                                              capsys):
    """``--weights auto`` on a device whose block RAM is smaller than the weights builds
    external-port designs, and the chosen one's cycles are confirmed in RTL."""
    from spinal_hw import size as sizing

    d, cfg, artifact = small
    dev = {"name": "tiny", "family": "xilinx7", "lut": 10**6, "ff": 10**6, "bram": 0,
           "dsp": 10**4}
    arrays = sizing.candidate_arrays(artifact, ArrayConfig(columns=4),
                                     ("broadcast", "row_parallel"),
                                     "auto", dev, "xilinx7")
    placed = {(a.dataflow, HardwareParams.from_artifact(artifact, a).external_weights)
              for a in arrays}
    assert placed == {("broadcast", True), ("row_parallel", False)}
    code, out, _ = size(capsys, d, cfg, "--latency-budget-ms", 100, "--weights", "external",
                        "--sim", "amaranth", "--out", d / "ext", "--json")
    assert code == 0
    result = json.loads(out)
    assert result["chosen"]["weights"] == "external"
    assert result["chosen"]["dataflow"] == "broadcast"
    assert result["rtl_check"]["cycles_equal"]
    table = brute_force(artifact)
    for p in json.loads((d / "ext" / "size.json").read_text())["points"]:
        assert p["weights"] == "external" and p["dataflow"] == "broadcast"
        # The same array with on-chip weights: no request latency, no beats.
        assert p["latency_ms"] > table["broadcast", p["columns"], p["neuron_share"],
                                       p["pe"]][0]


def test_bad_dataflow_and_weights(small, capsys):
    d, cfg, _ = small
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 1, "--dataflow", "systolic",
                        "--out", d / "y")
    assert code == 2 and "--dataflow must list some of broadcast, row_parallel" in err
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 1, "--dataflow",
                        "row_parallel", "--weights", "external", "--out", d / "y")
    assert code == 2 and "--weights external needs the broadcast dataflow" in err
    assert not (d / "y").exists()


def test_the_worst_case_and_a_spike_rate_are_activities_by_their_definition(small):
    _, _, artifact = small
    n_in = [q.n_in for q in artifact.layers]           # 6, 10, 10: fc1, block, integrator
    worst = Activity.worst(artifact)
    assert worst.active_inputs.tolist() == [n_in]
    assert worst.nonzero_inputs.tolist() == [[[n] * 2 for n in n_in]]
    spiking = [q.n_out for q in artifact.layers if q.kind == "lif"]
    assert worst.spike_counts.tolist() == [[[n] * 2 for n in spiking]]
    rate = Activity.at_rate(artifact, 0.25)
    # ceil(n x 0.25) non-zero per step, ceil(n x (1 - 0.75^2)) = ceil(n x 0.4375) in the
    # window; the input layer stays dense.
    assert rate.nonzero_inputs[0, :, 0].tolist() == [6, *(-(-n // 4) for n in n_in[1:])]
    assert rate.active_inputs[0].tolist() == [6, *(int(np.ceil(n * 0.4375)) for n in n_in[1:])]
    assert rate.spike_counts[0, :, 1].tolist() == [-(-n // 4) for n in spiking]
    with pytest.raises(InputError, match=r"--spike-rate must be in \(0, 1\], not 0"):
        Activity.at_rate(artifact, 0)


def test_the_golden_activity_is_the_golden_result_s(small):
    _, _, artifact = small
    x = synthetic_latents(3, 2, 6, 9)
    act = Activity.from_latents(artifact, x)
    golden = GoldenModel(artifact)
    ref = golden(golden.quantize_input(x)[0])
    assert len(act) == 3
    for k, layer in enumerate(ref.layers):
        assert np.array_equal(act.active_inputs[:, k], layer.active_inputs)
        assert np.array_equal(act.nonzero_inputs[:, k], layer.nonzero_inputs)
    assert np.array_equal(act.spike_counts, ref.spike_counts)
    hw = HardwareParams.from_artifact(artifact)
    for key, value in expected_counters(hw, ref).items():
        assert np.array_equal(expected_counters(hw, act)[key], value), key


def test_shared_neuron_units_are_searched_at_multiples_of_their_share(small):
    from spinal_hw import size as sizing

    _, _, artifact = small
    arrays = sizing.candidate_arrays(artifact, ArrayConfig(columns=4), ("broadcast",),
                                     "on-chip", None, "xilinx7", None, (1, 4))
    columns = sizing.candidate_columns(artifact)
    assert sorted(a.columns for a in arrays if a.neuron_share == 1) == columns
    assert sorted(a.columns for a in arrays if a.neuron_share == 4) == \
        sorted({-(-c // 4) * 4 for c in columns})
    assert {a.neuron_share for a in arrays} == {1, 4}


def test_bad_neuron_share_list(small, capsys):
    d, cfg, _ = small
    for bad in ("0", "two", ""):
        code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 1, "--neuron-share", bad,
                            "--out", d / "s")
        assert code == 2 and err.count("\n") == 1
        assert "--neuron-share must list integers >= 1, comma-separated" in err
    assert not (d / "s").exists()


def test_the_fastest_design_that_fits_and_what_binds(small):
    """Brute force over the model: the fastest design within a device's LUTs, and the
    smallest faster one named with its overshoot."""
    from spinal_hw import size as sizing

    _, _, artifact = small
    # The search's shapes: the smallest count of each tiling, rounded up to each share.
    counts = sizing.candidate_columns(artifact)
    table = {k: v for k, v in brute_force(artifact).items()
             if k[1] in {-(-c // k[2]) * k[2] for c in counts}}
    luts = sorted(lut for _, lut in table.values())
    dev = {"name": "half", "family": "xilinx7", "lut": luts[len(luts) // 2], "ff": 10**7,
           "bram": 10**6, "dsp": 10**6}
    config = Config(array=ArrayConfig(columns=4, clock_mhz=CLOCK_MHZ))
    result = sizing.search_fastest(artifact, config, "xilinx7", dev,
                                   Activity.worst(artifact), weights="on-chip")
    chosen = result["chosen"]
    fits = {k: v for k, v in table.items() if v[1] <= dev["lut"]}
    assert chosen["latency_ms"] == pytest.approx(min(lat for lat, _ in fits.values()))
    assert chosen["lut"] <= dev["lut"] and chosen["passes"]
    binding = result["binding"]
    assert binding["constraint"] == "device capacity"
    assert binding["next_faster"]["latency_ms"] < chosen["latency_ms"]
    assert set(binding["over_device"]) == {"lut"} and "lut" in binding["text"]
    roomy = dict(dev, lut=10**9)
    free = sizing.search_fastest(artifact, config, "xilinx7", roomy, Activity.worst(artifact),
                                 weights="on-chip")
    assert free["binding"]["constraint"] == "none in the device"
    assert free["chosen"]["latency_ms"] == pytest.approx(min(lat for lat, _ in table.values()))


def test_fastest_needs_a_device_and_reports_its_binding(small, capsys):
    d, cfg, _ = small
    code, _, err = size(capsys, d, cfg, "--fastest", "--sim", "none", "--out", d / "f")
    assert code == 2 and err.count("\n") == 1 and "--fastest needs --device" in err
    assert not (d / "f").exists()
    code, out, _ = size(capsys, d, cfg, "--fastest", "--device", "xc7a35t", "--sim", "amaranth",
                        "--out", d / "f")
    assert code == 0 and "binding: " in out
    saved = json.loads((d / "f" / "size.json").read_text())
    assert saved["rtl_check"]["cycles_equal"] and saved["binding"]["text"] in out


def test_the_external_bus_width_of_the_streamed_designs_is_an_option(small, capsys):
    d, cfg, _ = small
    sweeps = {}
    for bus in (8, 256):
        code, _, _ = size(capsys, d, cfg, "--latency-budget-ms", 100, "--weights", "external",
                          "--external-bus-bits", bus, "--sim", "none", "--out", d / f"bus{bus}")
        assert code == 0
        sweeps[bus] = {key(p): p for p in
                       json.loads((d / f"bus{bus}" / "size.json").read_text())["points"]}
    assert {p["array"]["external_bus_bits"] for p in sweeps[8].values()} == {8}
    # A narrower port takes more beats per weight row (a row of one 8-bit column is one beat
    # on both): no shape is faster, and those with wide rows are slower.
    assert all(sweeps[8][k]["cycles"] >= sweeps[256][k]["cycles"] for k in sweeps[8])
    assert any(sweeps[8][k]["cycles"] > sweeps[256][k]["cycles"] for k in sweeps[8] if k[1] > 1)
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 1, "--external-bus-bits", 5000,
                        "--out", d / "bus")
    assert code == 2 and "array.external_bus_bits must be in [1, 4096]" in err
    assert not (d / "bus").exists()


def test_an_impossible_budget_quotes_the_fastest_searched_design_not_the_widest(small):
    # Through the external port a row of the widest array takes as many beats for the
    # 3-output layer as for the widest one, so a narrower array is faster: the message
    # once quoted the widest array (one tile per layer) as "the fastest design".
    from spinal_hw import size as sizing
    from spinal_hw.errors import SizingError

    _, _, artifact = small
    config = Config(array=ArrayConfig(columns=4, clock_mhz=CLOCK_MHZ, external_bus_bits=16))
    act = Activity.worst(artifact)
    roomy = sizing.search(artifact, config, 100.0, "xilinx7", None, act, weights="external")
    quickest = min(roomy["points"], key=lambda p: (p["latency_ms"], p["lut"]))
    widest = max(p["columns"] for p in roomy["points"])
    assert roomy["fastest"]["latency_ms"] == quickest["latency_ms"]
    assert roomy["fastest"]["columns"] == quickest["columns"] < widest
    assert 0 < roomy["fastest"]["weight_rows"] < roomy["fastest"]["cycles"]
    with pytest.raises(SizingError) as err:
        sizing.search(artifact, config, quickest["latency_ms"] / 2, "xilinx7", None, act,
                      weights="external")
    text = str(err.value)
    assert f"the fastest searched design ({quickest['columns']} columns" in text
    assert f"it needs {quickest['latency_ms']:.4g} ms, 100.0% over the budget" in text


def test_a_bus_width_the_shell_cannot_take_is_refused_before_the_sweep(small, tmp_path, capsys,
                                                                       monkeypatch):
    d, _, _ = small
    cfg = tmp_path / "bus16.yaml"
    cfg.write_text(f"array:\n  columns: 4\n  clock_mhz: {CLOCK_MHZ}\n  external_bus_bits: 16\n")
    import spinal_hw.size

    def no_sweep(*args, **kwargs):
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(spinal_hw.size, "search", no_sweep)
    out = tmp_path / "out"
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 10, "--weights", "external",
                        "--sim", "verilator-axi", "-o", out)
    assert code == 2 and not out.exists()
    assert err.strip().count("\n") == 0
    assert "array.external_bus_bits: 16 is not a data width the AXI4 read master takes" in err


@pytest.mark.parametrize("source", ["config", "option"])
def test_a_bus_width_the_shell_cannot_take_names_where_it_came_from(small, tmp_path, capsys,
                                                                    monkeypatch, source):
    """`size --sim verilator-axi --weights external` with a 48-bit external bus said
    "array.external_bus_bits: 48 is not ..." naming neither the config file that set it nor
    --external-bus-bits when the option did. The one line names the one it came from."""
    d, _, _ = small
    cfg = tmp_path / "bus.yaml"
    bits = 48 if source == "config" else 64
    cfg.write_text(f"array:\n  columns: 4\n  clock_mhz: {CLOCK_MHZ}\n  external_bus_bits: {bits}\n")
    import spinal_hw.size

    def no_sweep(*args, **kwargs):
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(spinal_hw.size, "search_fastest", no_sweep)
    extra = ["--external-bus-bits", 48] if source == "option" else []
    out = tmp_path / "out"
    code, _, err = size(capsys, d, cfg, "--fastest", "--device", "xc7a35t", "--weights",
                        "external", "--sim", "verilator-axi", *extra, "-o", out)
    assert code == 2 and not out.exists() and err.strip().count("\n") == 0, err
    expected = (f"{cfg}: array.external_bus_bits: 48 is not a data width" if source == "config"
                else "--external-bus-bits 48: not a data width")
    assert expected in err and "expected one of 64, 128, 256, 512, 1024" in err, err


def test_pe_multiply_reproduces_the_multiplying_search(small, capsys):
    """``--pe multiply`` searches what the search was before bit-serial PEs: the smallest
    passing multiplying design by brute force over multiplying designs alone, and the same
    multiplying points as the default search (which has the bit-serial ones beside)."""
    d, cfg, artifact = small
    table = brute_force(artifact, pes=("multiply",))
    latencies = sorted({lat for lat, _ in table.values()})
    budget = latencies[len(latencies) // 2]
    expected, _ = smallest_passing(table, budget)
    sweeps = {}
    for name, extra in (("multiply", ["--pe", "multiply"]), ("all", [])):
        code, _, _ = size(capsys, d, cfg, "--latency-budget-ms", budget, "--sim", "none",
                          "--out", d / f"pe-{name}", *extra)
        assert code == 0
        sweeps[name] = json.loads((d / f"pe-{name}" / "size.json").read_text())
    only = sweeps["multiply"]
    assert key(only["chosen"]) == expected
    assert only["chosen"]["lut"] == pytest.approx(table[expected][1])
    assert {p["pe"] for p in only["points"]} == {"multiply"}
    both = [p for p in sweeps["all"]["points"] if p["pe"] == "multiply"]
    assert [key(p) for p in both] == [key(p) for p in only["points"]]
    assert [p["lut"] for p in both] == [p["lut"] for p in only["points"]]
    assert {p["pe"] for p in sweeps["all"]["points"]} == set(PE_KINDS)


def _dsp_bound_device(points):
    """A device of ample LUTs, FFs and block RAM whose DSPs hold the bit-serial design with
    the fewest but no multiplying one."""
    serial = min(p["dsp"] for p in points if p["pe"] == "bit_serial")
    multiplying = min(p["dsp"] for p in points if p["pe"] == "multiply")
    assert serial < multiplying, "the bit-serial PEs must take no DSP"
    return {"name": "few-dsp", "family": "xilinx7", "lut": 10**7, "ff": 10**7, "bram": 10**6,
            "dsp": serial}


def _dsp_bound(small):
    """The small network on 4 columns, its worst-case activity, the sweep on no device and
    the device of :func:`_dsp_bound_device` for it."""
    from spinal_hw import size as sizing

    _, _, artifact = small
    config = Config(array=ArrayConfig(columns=4, clock_mhz=CLOCK_MHZ))
    act = Activity.worst(artifact)
    roomy = sizing.search(artifact, config, 100.0, "xilinx7", None, act, weights="on-chip")
    return artifact, config, act, roomy, _dsp_bound_device(roomy["points"])


def test_with_dsps_binding_the_bit_serial_pes_win(small, capsys):
    """Where the device's DSPs cannot hold any multiplying array, the bit-serial designs (no
    DSP in their PEs) are what fits: both searches choose one, and the multiplying search
    alone names the DSPs as what binds."""
    from spinal_hw import size as sizing
    from spinal_hw.errors import SizingError

    artifact, config, act, roomy, dev = _dsp_bound(small)
    fastest = sizing.search_fastest(artifact, config, "xilinx7", dev, act, weights="on-chip")
    assert fastest["chosen"]["pe"] == "bit_serial" and fastest["chosen"]["dsp"] <= dev["dsp"]
    assert all("dsp" in p["over_device"] for p in fastest["points"] if p["pe"] == "multiply")
    budget = sizing.search(artifact, config, 100.0, "xilinx7", dev, act, weights="on-chip")
    assert budget["chosen"]["pe"] == "bit_serial"
    for search in (lambda **kw: sizing.search_fastest(artifact, config, "xilinx7", dev, act,
                                                      **kw),
                   lambda **kw: sizing.search(artifact, config, 100.0, "xilinx7", dev, act,
                                              **kw)):
        with pytest.raises(SizingError, match=r"device capacity: .*multiply PEs.* dsp [\d.]+ > "):
            search(weights="on-chip", pes=("multiply",))
    # Where the DSPs do not bind, the budget's choice may be either kind, but never one that
    # misses it; the bit-serial design of the same shape is never faster.
    by_shape = {key(p): p for p in roomy["points"]}
    for k, p in by_shape.items():
        if k[3] == "bit_serial":
            twin = by_shape[(*k[:3], "multiply")]
            assert p["cycles"] >= twin["cycles"] and p["dsp"] < twin["dsp"], k


def test_with_dsps_binding_the_faster_design_named_is_the_nearest_to_fitting(small):
    """What stops a faster design on a device whose DSPs bind: `--fastest` named "the
    smallest faster design", the multiplying array of fewest LUTs, far over on DSPs, where a
    faster bit-serial array is barely over. The binding names the faster design least over
    on its worst resource."""
    import math

    from spinal_hw import size as sizing

    artifact, config, act, roomy, dev = _dsp_bound(small)

    def sized(dsp):
        result = sizing.search_fastest(artifact, config, "xilinx7", {**dev, "dsp": dsp}, act,
                                       weights="on-chip")
        faster = [p for p in result["points"]
                  if p["latency_ms"] < result["chosen"]["latency_ms"]]
        fewest = min(faster, key=lambda p: p["lut"]) if faster else None
        nearest = min(faster, key=lambda p: (math.ceil(p["dsp"]), p["lut"])) if faster else None
        return result, faster, fewest, nearest

    # A device of as many DSPs as some bit-serial design takes, where the two rules name
    # different designs (which depends on the calibration's coefficients).
    serial = sorted({p["dsp"] for p in roomy["points"] if p["pe"] == "bit_serial"})
    result, faster, fewest_luts, nearest = next(
        (r for r in map(sized, serial) if r[1] and r[2] is not r[3]
         and r[2]["pe"] == "multiply" and r[3]["pe"] == "bit_serial"), (None,) * 4)
    assert result is not None, "no device where the two rules differ"
    assert all(set(p["over_device"]) == {"dsp"} for p in faster)
    assert math.ceil(nearest["dsp"]) < math.ceil(fewest_luts["dsp"])
    binding = result["binding"]
    assert {k: binding["next_faster"][k] for k in ("columns", "neuron_share", "pe")} == \
        {k: nearest[k] for k in ("columns", "neuron_share", "pe")}
    assert binding["over_device"] == nearest["over_device"]
    assert binding["next_faster"]["model_caveats"] == nearest["model_caveats"]
    assert "the faster design nearest to fitting" in binding["text"]
    assert f"dsp {math.ceil(nearest['dsp'])} > " in binding["text"]


def test_bad_pe_list(small, capsys):
    d, cfg, _ = small
    for bad in ("adder", "multiply,adder", ""):
        code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 1, "--pe", bad,
                            "--out", d / "p")
        assert code == 2 and err.count("\n") == 1, err
        assert "--pe must list some of multiply, bit_serial, comma-separated" in err
    assert not (d / "p").exists()


def test_the_fastest_record_is_what_size_finds_today(tmp_path, monkeypatch, capsys):
    """bench/results/fastest.json (the docs' table of the fastest design per part) against
    today's models: one part sized again by its recorded command gives the recorded result,
    so a change to the cycle, resource or energy model that moves it fails here until
    bench/fastest.py is run again."""
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "bench"))
    try:
        import fastest
    finally:
        sys.path.remove(str(root / "bench"))
    record = json.loads(fastest.RECORD.read_text())
    assert [r["device"] for r in record["runs"] if r["pe"] is None] == list(fastest.DEVICES)
    monkeypatch.chdir(tmp_path)
    assert main(record["latents"]) == 0
    run = next(r for r in record["runs"] if r["device"] == "xc7k325t" and r["pe"] is None)
    assert run["argv"] == [*fastest.size_argv("xc7k325t"), "--json"]
    capsys.readouterr()
    assert main(run["argv"]) == 0
    assert json.loads(capsys.readouterr().out) == run["result"]


def test_a_utilisation_leaves_that_share_of_the_luts_and_ffs_to_place_and_route(small):
    """``--utilisation U``: the fastest design within ``floor(U x LUTs)`` (and FFs) of the
    device, its block RAM and DSPs whole; the device's own counts kept beside; at 1 the
    device itself."""
    from spinal_hw import size as sizing

    artifact, config, act, roomy, _ = _dsp_bound(small)
    luts = max(p["lut"] for p in roomy["points"])
    dev = {"name": "many", "family": "xilinx7", "lut": math.ceil(luts), "ff": 10**7,
           "bram": 10**6, "dsp": 10**6}
    assert sizing.usable_device(dev, 1) is dev
    whole = sizing.search_fastest(artifact, config, "xilinx7", dev, act, weights="on-chip")
    half = sizing.usable_device(dev, 0.5)
    assert half["lut"] == math.ceil(luts) // 2 and half["ff"] == 10**7 // 2
    assert (half["bram"], half["dsp"]) == (dev["bram"], dev["dsp"])
    assert half["capacity"] == {"lut": dev["lut"], "ff": dev["ff"]}
    assert half["name"] == "many at 50% of its LUTs and FFs"
    cut = sizing.search_fastest(artifact, config, "xilinx7", half, act, weights="on-chip")
    within = [p for p in cut["points"] if math.ceil(p["lut"]) <= half["lut"]]
    best = min(within, key=lambda p: (p["latency_ms"], p["lut"]))
    assert {k: cut["chosen"][k] for k in ("columns", "neuron_share", "pe", "dataflow")} == \
        {k: best[k] for k in ("columns", "neuron_share", "pe", "dataflow")}
    assert cut["chosen"]["latency_ms"] > whole["chosen"]["latency_ms"]
    assert "lut" in cut["binding"]["over_device"] and "at 50% of its LUTs" in \
        cut["binding"]["text"]


@pytest.mark.parametrize("bad", ["0", "1.5", "nan", "-0.2", "inf"])
def test_a_utilisation_outside_0_to_1_is_one_line_exit_2(small, capsys, bad):
    d, cfg, _ = small
    code, _, err = size(capsys, d, cfg, "--fastest", "--device", "xc7a35t", "--utilisation",
                        bad, "--sim", "none", "--out", d / "u")
    assert code == 2 and err.count("\n") == 1 and "--utilisation" in err, err
    assert not (d / "u").exists()


def test_a_utilisation_needs_a_device_and_is_recorded(small, capsys):
    d, cfg, _ = small
    code, _, err = size(capsys, d, cfg, "--latency-budget-ms", 100, "--utilisation", 0.8,
                        "--sim", "none", "--out", d / "u")
    assert code == 2 and err.count("\n") == 1 and "--utilisation needs --device" in err
    code, out, _ = size(capsys, d, cfg, "--fastest", "--device", "xc7a35t", "--utilisation",
                        0.8, "--sim", "none", "--out", d / "u", "--json")
    assert code == 0
    device = json.loads((d / "u" / "size.json").read_text())["device"]
    assert device["utilisation"] == 0.8 and device["capacity"]["lut"] == 20800
    assert device["lut"] == math.floor(0.8 * 20800) == json.loads(out)["device"]["lut"]


def test_explore_cuts_its_device_to_a_utilisation_as_size_does():
    """``explore`` reads --device and --utilisation as ``size`` does (the shared
    ``sizing_device``): the device it searches within is cut, and --utilisation without a
    device is refused."""
    from spinal_hw.cli import build_parser
    from spinal_hw.cli.options import sizing_device
    from spinal_hw.errors import InputError

    parse = build_parser().parse_args
    base = ["explore", "--config", "compact", "--latency-budget-ms", "1", "-o", "x"]
    dev, family = sizing_device(parse([*base, "--device", "xc7a35t", "--utilisation", "0.5"]))
    assert (dev["lut"], dev["ff"], dev["dsp"], family) == (10400, 20800, 90, "xilinx7")
    assert dev["capacity"] == {"lut": 20800, "ff": 41600}
    with pytest.raises(InputError, match="--utilisation needs --device"):
        sizing_device(parse([*base, "--utilisation", "0.5"]))
