"""Energy model: RTL counters equal the golden model's, so do the energies; each term is its
count x its coefficient; bad coefficient files and counters are one-line errors."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import yaml

from quantize.artifact import save_artifact
from quantize.golden import Activity, GoldenModel
from quantize.latents import synthetic_latents
from sim.amaranth_backend import run_amaranth
from spinal_hw.cli import main
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.cycle_model import expected_counters
from spinal_hw.energy import COEFFICIENT_DIR, EVENTS, energy_per_inference, load_coefficients
from spinal_hw.errors import ConfigError, InputError
from spinal_hw.params import HardwareParams

from .conftest import quantised

FAMILIES = ("xilinx7", "ecp5", "ice40")


@pytest.fixture(scope="module")
def design():
    net = NetworkConfig(d_in=6, hidden=9, blocks=1, integrator=5, d_out=3, timesteps=3)
    _, artifact = quantised(net, 11)
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4))
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(5, 3, 6, 2))
    ref = golden(xq)
    return artifact, hw, xq, ref


def test_rtl_counters_equal_golden_and_give_the_same_energy(design):
    _, hw, xq, ref = design
    run = run_amaranth(hw, xq)
    expected = expected_counters(hw, ref)
    for key in ("cycles", "weight_reads", "accumulates", "spike_counts"):
        assert np.array_equal(run.counters[key], expected[key]), key
    assert ref.spike_counts.sum() > 0
    for family in FAMILIES:
        assert energy_per_inference(hw, run.counters, family) == \
            energy_per_inference(hw, expected, family)


def test_every_term_is_count_times_coefficient(design):
    _, hw, _, ref = design
    counters = expected_counters(hw, ref)
    for family in FAMILIES:
        raw = yaml.safe_load((COEFFICIENT_DIR / f"{family}.yaml").read_text())
        ev = {k: v["value"] for k, v in raw["events"].items()}
        e = energy_per_inference(hw, counters, family)
        b = e["breakdown_uj"]
        assert sum(b.values()) == pytest.approx(e["energy_uj"])
        cycles = counters["cycles"].mean()
        latency_s = cycles / (hw.array.clock_mhz * 1e6)
        assert e["latency_us"] == pytest.approx(latency_s * 1e6)
        assert b["static"] == pytest.approx(raw["static_mw"]["value"] * 1e-3 * latency_s * 1e6)
        assert b["accumulate"] == pytest.approx(counters["accumulates"].mean()
                                                * ev["accumulate_pj"] * 1e-6)
        assert b["weight_read"] == pytest.approx(
            counters["weight_reads"].mean() * hw.array.columns * hw.num.weight_bits
            * ev["weight_read_pj_per_bit"] * 1e-6)
        assert b["spike"] == pytest.approx(ref.spike_counts.sum(axis=(1, 2)).mean()
                                           * ev["spike_pj"] * 1e-6)
        pes = hw.rows * hw.array.columns
        assert b["clock"] == pytest.approx(cycles * (pes * ev["clock_pj_per_pe_cycle"]
                                                     + ev["control_pj_per_cycle"]) * 1e-6)
        assert e["power_mw"] == pytest.approx(e["energy_uj"] / e["latency_us"] * 1e3)
        json.dumps(e)


def test_weights_read_through_the_external_port_cost_dram_energy(design):
    """An external-weight design (its RTL counters equal the golden model's) reads its
    weight bits at ``external_read_pj_per_bit``; the on-chip design at the block-RAM rate."""
    artifact, hw, xq, ref = design
    ext = HardwareParams.from_artifact(artifact, ArrayConfig(
        columns=4, weight_budget_kbit=0, external_bus_bits=16, external_latency=4))
    assert ext.external_weights
    run = run_amaranth(ext, xq)
    expected = expected_counters(ext, ref)
    assert np.array_equal(run.counters["weight_reads"], expected["weight_reads"])
    assert np.array_equal(run.counters["cycles"], expected["cycles"])
    ev = load_coefficients("xilinx7")["events"]
    e = energy_per_inference(ext, run.counters)
    assert e["weights"] == "external" and energy_per_inference(hw, expected)["weights"] == \
        "on-chip"
    bits = run.counters["weight_reads"].mean() * ext.array.columns * ext.num.weight_bits
    assert e["breakdown_uj"]["weight_read"] == pytest.approx(
        bits * ev["external_read_pj_per_bit"] * 1e-6)
    assert ev["external_read_pj_per_bit"] > ev["weight_read_pj_per_bit"]


def test_more_activity_costs_more_energy(design):
    _, hw, _, ref = design
    counters = expected_counters(hw, ref)
    busier = {k: v * 2 for k, v in counters.items()}
    low, high = (energy_per_inference(hw, c) for c in (counters, busier))
    for term in ("static", "clock", "accumulate", "weight_read", "spike"):
        assert high["breakdown_uj"][term] == pytest.approx(2 * low["breakdown_uj"][term])
    for term in ("neuron_update", "writeback", "io"):
        assert high["breakdown_uj"][term] == pytest.approx(low["breakdown_uj"][term])


def test_an_activity_costs_the_energy_of_its_predicted_counters(design):
    artifact, hw, _, ref = design
    golden = energy_per_inference(hw, ref.activity)
    assert golden == energy_per_inference(hw, expected_counters(hw, ref))
    worst = energy_per_inference(hw, Activity.worst(artifact))
    sparse = energy_per_inference(hw, Activity.at_rate(artifact, 0.05))
    # Every input active at every step and every neuron spiking is the most any vector
    # can cost; a sparse rate costs less.
    assert worst["energy_uj"] >= golden["energy_uj_max"] > 0
    assert sparse["energy_uj"] < worst["energy_uj"]
    assert worst["inferences"] == 1


def test_every_family_file_names_a_source_for_every_coefficient():
    for family in FAMILIES:
        coef = load_coefficients(family)
        assert set(coef["events"]) == set(EVENTS)
        raw = yaml.safe_load((COEFFICIENT_DIR / f"{family}.yaml").read_text())
        assert all(raw["events"][e]["source"].strip() for e in EVENTS)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["events"]["spike_pj"].pop("source"), "'events.spike_pj' must be a mapping"),
    (lambda d: d["events"].pop("accumulate_pj"), "missing event 'events.accumulate_pj'"),
    (lambda d: d["events"].update(bogus_pj={"value": 1, "source": "x"}),
     "unknown event 'events.bogus_pj'"),
    (lambda d: d["static_mw"].update(value=-1), "'static_mw.value' must be a number >= 0"),
    (lambda d: d.update(family="ecp5"), "'family' is 'ecp5'"),
])
def test_bad_coefficient_files_are_one_line_errors(tmp_path, edit, message):
    data = yaml.safe_load((COEFFICIENT_DIR / "xilinx7.yaml").read_text())
    edit(data)
    path = tmp_path / "xilinx7.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=message) as err:
        load_coefficients("xilinx7", path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


@pytest.fixture(scope="module")
def serial(design):
    """The design's network with bit-serial PEs (``array.pe: bit_serial``), its RTL run."""
    artifact, _, xq, _ = design
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, pe="bit_serial"))
    return hw, run_amaranth(hw, xq)


def test_a_bit_serial_design_pays_an_add_per_counted_plane_cycle(design, serial):
    """Its RTL counters equal the golden model's; the accumulate term is those counted
    plane cycles x ``serial_add_pj``, never ``accumulate_pj``."""
    _, _, _, ref = design
    hw, run = serial
    assert hw.bit_serial and max(hw.planes(layer) for layer in hw.layers) > 1
    expected = expected_counters(hw, ref)
    for key in ("cycles", "weight_reads", "accumulates", "spike_counts"):
        assert np.array_equal(run.counters[key], expected[key]), key
    for family in FAMILIES:
        ev = load_coefficients(family)["events"]
        assert ev["serial_add_pj"] != ev["accumulate_pj"]
        e = energy_per_inference(hw, run.counters, family)
        assert e == energy_per_inference(hw, expected, family)
        assert e["breakdown_uj"]["accumulate"] == pytest.approx(
            run.counters["accumulates"].mean() * ev["serial_add_pj"] * 1e-6)
        assert sum(e["breakdown_uj"].values()) == pytest.approx(e["energy_uj"])


def test_multiplying_and_bit_serial_designs_differ_in_the_accumulate_term(design, serial):
    """Of the same network and activity: the multiplying design pays ``accumulate_pj`` per
    non-zero operand x neuron, the bit-serial one ``serial_add_pj`` per such pair and
    plane of its layer; the terms that do not follow the PEs are the same."""
    _, hw_mul, _, ref = design
    hw_ser, _ = serial
    nonzero = ref.activity.nonzero_inputs.sum(axis=-1)
    pairs = [nonzero[:, layer.index].mean() * layer.n_out for layer in hw_mul.layers]
    planes = [hw_ser.planes(layer) for layer in hw_ser.layers]
    assert planes[0] == hw_ser.num.input_bits and set(planes[1:]) == {1}
    for family in FAMILIES:
        ev = load_coefficients(family)["events"]
        mul, ser = (energy_per_inference(hw, ref.activity, family)["breakdown_uj"]
                    for hw in (hw_mul, hw_ser))
        assert mul["accumulate"] == pytest.approx(sum(pairs) * ev["accumulate_pj"] * 1e-6)
        assert ser["accumulate"] == pytest.approx(
            sum(p * n for p, n in zip(planes, pairs, strict=True)) * ev["serial_add_pj"] * 1e-6)
        for term in ("neuron_update", "writeback", "spike", "io"):
            assert ser[term] == mul[term], term


def test_serial_add_pj_is_read_for_bit_serial_designs_only(design, serial, tmp_path):
    """A changed ``serial_add_pj`` moves a bit-serial design's energy and leaves a
    multiplying design's, figure for figure, as it was."""
    _, hw_mul, _, ref = design
    hw_ser, _ = serial
    data = yaml.safe_load((COEFFICIENT_DIR / "xilinx7.yaml").read_text())
    data["events"]["serial_add_pj"]["value"] *= 10
    path = tmp_path / "xilinx7.yaml"
    path.write_text(yaml.safe_dump(data))

    def energy(hw, file=None):
        e = energy_per_inference(hw, ref.activity, "xilinx7", file)
        return {k: v for k, v in e.items() if k != "coefficients"}

    assert energy(hw_mul, path) == energy(hw_mul)
    base, changed = energy(hw_ser), energy(hw_ser, path)
    assert changed["breakdown_uj"]["accumulate"] == pytest.approx(
        10 * base["breakdown_uj"]["accumulate"])
    assert changed["breakdown_uj"]["clock"] == base["breakdown_uj"]["clock"]


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_gives_serial_add_pj_scaled_like_its_accumulate(family):
    """The add is the 32-bit add of ``accumulate_pj`` without its multiply (a third of
    it, [H14]), scaled to the family by the same process factor; its source says the
    charge is an upper bound."""
    ev = load_coefficients(family)["events"]
    base = load_coefficients("xilinx7")["events"]
    assert 0 < ev["serial_add_pj"] < ev["accumulate_pj"]
    assert ev["serial_add_pj"] / ev["accumulate_pj"] == pytest.approx(0.1 / 0.3, rel=0.01)
    assert ev["serial_add_pj"] / base["serial_add_pj"] == pytest.approx(
        ev["accumulate_pj"] / base["accumulate_pj"], rel=0.01)
    source = yaml.safe_load((COEFFICIENT_DIR / f"{family}.yaml").read_text())[
        "events"]["serial_add_pj"]["source"]
    assert "[H14]" in source and "upper bound" in source


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("edit, message", [
    (lambda e: e.pop("serial_add_pj"), "missing event 'events.serial_add_pj'"),
    (lambda e: e["serial_add_pj"].update(value=-0.5),
     "'events.serial_add_pj.value' must be a number >= 0, not -0.5"),
])
def test_a_missing_or_negative_serial_add_pj_is_refused(tmp_path, family, edit, message):
    data = yaml.safe_load((COEFFICIENT_DIR / f"{family}.yaml").read_text())
    edit(data["events"])
    path = tmp_path / f"{family}.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=message) as err:
        load_coefficients(family, path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)

def test_unknown_family_and_bad_counters(design):
    _, hw, _, ref = design
    counters = expected_counters(hw, ref)
    with pytest.raises(ConfigError, match="no energy coefficients for family 'stratix'"):
        energy_per_inference(hw, counters, "stratix")
    with pytest.raises(InputError, match="missing counter 'accumulates'"):
        energy_per_inference(hw, {k: v for k, v in counters.items() if k != "accumulates"})
    with pytest.raises(InputError, match="'weight_reads' has 2 inferences"):
        energy_per_inference(hw, {**counters, "weight_reads": counters["weight_reads"][:2]})


def test_verify_reports_the_energy_of_the_rtl_counters(design, tmp_path, capsys):
    artifact, hw, _, _ = design
    save_artifact(artifact, tmp_path / "art")
    capsys.readouterr()
    assert main(["verify", "--artifact", str(tmp_path / "art"), "--sim", "amaranth",
                 "--vectors", "3", "--seed", "4", "--json",
                 "--config", str(_array_yaml(tmp_path, 4))]) == 0
    out = json.loads(capsys.readouterr().out)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(3, 3, 6, 4))
    expect = energy_per_inference(hw, expected_counters(hw, golden(xq)))
    assert out["energy"] == expect
    assert out["energy_uj"] == expect["energy_uj"] > 0


def _array_yaml(tmp_path, columns):
    path = tmp_path / "array.yaml"
    path.write_text(f"array:\n  columns: {columns}\n")
    return path


# -- every figure of energy_per_inference by hand --------------------------------------------

# Coefficients that tell every term apart (pJ, mW); the keys are those of the family files.
HAND_COEFFICIENTS = {"accumulate_pj": 1, "serial_add_pj": 2, "weight_read_pj_per_bit": 3,
                     "external_read_pj_per_bit": 4, "neuron_update_pj": 5, "writeback_pj": 6,
                     "spike_pj": 7, "io_word_pj": 8, "clock_pj_per_pe_cycle": 9,
                     "control_pj_per_cycle": 10}
# Two inferences: cycles, weight rows read, accumulates, spikes [2 layers, 2 steps].
HAND_COUNTERS = {"cycles": np.array([100, 300]), "weight_reads": np.array([10, 20]),
                 "accumulates": np.array([50, 70]),
                 "spike_counts": np.array([[[1, 2], [3, 4]], [[0, 0], [0, 1]]])}


def _hand_file(tmp_path, static_mw=1000.0):
    path = tmp_path / "xilinx7.yaml"
    path.write_text(yaml.safe_dump({
        "family": "xilinx7", "static_mw": {"value": static_mw, "source": "by hand"},
        "events": {k: {"value": v, "source": "by hand"}
                   for k, v in HAND_COEFFICIENTS.items()}}))
    return path


@pytest.mark.parametrize("array, accumulate, weight_read", [
    ({}, [50, 70], [960, 1920]),                              # 1 pJ; 10 x 4 x 8 x 3 pJ
    ({"pe": "bit_serial"}, [100, 140], [960, 1920]),          # serial_add_pj: 2 pJ
    ({"weight_budget_kbit": 0, "external_bus_bits": 16, "external_latency": 4},
     [50, 70], [1280, 2560]),                                 # external: 10 x 4 x 8 x 4 pJ
])
def test_energy_of_hand_counters_is_the_documented_sum(design, tmp_path, array, accumulate,
                                                       weight_read):
    # The module's network: layers 6 -> 9, 9 -> 9, 9 -> 3 (3, 3 and 1 tiles of 4 columns),
    # T = 3, 8-bit weights, here at 100 MHz (latency 1 and 3 us). Per inference, in pJ:
    # static 1 W x latency = 1e6 and 3e6; clock cycles x (3 x 4 x 9 + 10) = 118 per cycle;
    # neuron updates (3 + 3 + 1) x 4 x 3 = 84, x 5; write-backs 9 + 9 + 3 = 21, x 6;
    # spikes 10 and 1, x 7; io 3 x (6 + 3) = 27 words, x 8.
    artifact = design[0]
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, clock_mhz=100.0,
                                                            **array))
    assert [(q.n_out, q.tiles) for q in hw.layers] == [(9, 3), (9, 3), (3, 1)]
    assert hw.num.weight_bits == 8 and hw.rows == 3
    e = energy_per_inference(hw, HAND_COUNTERS, "xilinx7", _hand_file(tmp_path))
    terms = {"static": [1e6, 3e6], "clock": [11800, 35400], "accumulate": accumulate,
             "weight_read": weight_read, "neuron_update": [420, 420],
             "writeback": [126, 126], "spike": [70, 7], "io": [216, 216]}
    assert list(e["breakdown_uj"]) == list(terms)
    for name, pj in terms.items():
        assert e["breakdown_uj"][name] == pytest.approx(sum(pj) / 2 * 1e-6, rel=1e-14), name
    totals = [sum(pj[n] for pj in terms.values()) for n in range(2)]
    assert e["energy_uj"] == pytest.approx(sum(totals) / 2 * 1e-6, rel=1e-14)
    assert e["energy_uj_min"] == pytest.approx(min(totals) * 1e-6, rel=1e-14)
    assert e["energy_uj_max"] == pytest.approx(max(totals) * 1e-6, rel=1e-14)
    assert e["latency_us"] == pytest.approx(2.0, rel=1e-14)
    # mean energy over mean latency: uJ / us is W
    assert e["power_mw"] == pytest.approx(sum(totals) / 2 * 1e-6 / 2.0 * 1e3, rel=1e-14)
    assert (e["family"], e["clock_mhz"], e["inferences"]) == ("xilinx7", 100.0, 2)
    assert e["coefficients"] == str(tmp_path / "xilinx7.yaml")
    assert e["weights"] == ("external" if "external_bus_bits" in array else "on-chip")
    assert e["events"] == pytest.approx({
        "cycles": 200, "accumulates": 60, "weight_bits_read": 15 * 4 * 8,
        "neuron_updates": 84, "writebacks": 21, "spikes": 5.5, "io_words": 27}, rel=1e-14)


def test_energy_per_family_is_each_familys_energy(design):
    from spinal_hw.energy import energy_per_family

    _, hw, _, ref = design
    counters = expected_counters(hw, ref)
    got = energy_per_family(hw, counters, ("ice40", "xilinx7"))
    assert list(got) == ["ice40", "xilinx7"]
    for family in ("ice40", "xilinx7"):
        assert got[family] == energy_per_inference(hw, counters, family)
    assert got["ice40"]["energy_uj"] != got["xilinx7"]["energy_uj"]


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["events"]["spike_pj"].update(note="x"), "'events.spike_pj' must be a mapping "
     "with exactly 'value' and 'source'"),
    (lambda d: d.update(static_mw=3.0), "'static_mw' must be a mapping"),
    (lambda d: d["events"]["io_word_pj"].update(value=True),
     "'events.io_word_pj.value' must be a number >= 0, not True"),
    (lambda d: d["events"]["io_word_pj"].update(value="1"),
     "'events.io_word_pj.value' must be a number >= 0, not '1'"),
    (lambda d: d["events"]["io_word_pj"].update(value=float("nan")),
     "'events.io_word_pj.value' must be a number >= 0, not nan"),
    (lambda d: d["events"]["io_word_pj"].update(source="  "),
     "'events.io_word_pj.source' must name where the value comes from"),
    (lambda d: d["events"]["io_word_pj"].update(source=3),
     "'events.io_word_pj.source' must name where the value comes from"),
    (lambda d: d.update(vendor="x"), "unknown key 'vendor'"),
    (lambda d: d.pop("static_mw"), "missing key 'static_mw'"),
    (lambda d: d.pop("events"), "missing key 'events'"),
    (lambda d: d.pop("family"), "missing key 'family'"),
    (lambda d: d.update(events=[1, 2]), "'events' must be a mapping"),
])
def test_more_bad_coefficient_files_are_one_line_errors(tmp_path, edit, message):
    data = yaml.safe_load((COEFFICIENT_DIR / "xilinx7.yaml").read_text())
    edit(data)
    path = tmp_path / "xilinx7.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=re.escape(message)) as err:
        load_coefficients("xilinx7", path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_a_coefficient_file_that_is_no_mapping_is_refused(tmp_path):
    path = tmp_path / "xilinx7.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_coefficients("xilinx7", path)
    with pytest.raises(ConfigError, match=r"no energy coefficients for family 'xilinx7' "
                       r"\(known: ecp5, ice40, xilinx7\)"):
        load_coefficients("xilinx7", tmp_path / "absent.yaml")


def test_zero_coefficients_are_allowed_and_cost_nothing(design, tmp_path):
    # ">= 0": a coefficient of 0 (an event the family does not pay) is valid
    artifact = design[0]
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, clock_mhz=100.0))
    e = energy_per_inference(hw, HAND_COUNTERS, "xilinx7", _hand_file(tmp_path, 0))
    assert e["breakdown_uj"]["static"] == 0.0
    assert load_coefficients("xilinx7", tmp_path / "xilinx7.yaml")["static_mw"] == 0.0


def test_no_cycles_is_no_power_rather_than_a_division_by_zero(design, tmp_path):
    # An inference of zero cycles (counters of nothing run) has no latency: its power is
    # reported as 0, its energy is the structural terms alone.
    artifact = design[0]
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, clock_mhz=100.0))
    zero = {"cycles": np.array([0]), "weight_reads": np.array([0]),
            "accumulates": np.array([0]), "spike_counts": np.zeros((1, 2, 3))}
    e = energy_per_inference(hw, zero, "xilinx7", _hand_file(tmp_path))
    assert e["latency_us"] == 0.0 and e["power_mw"] == 0.0
    assert e["energy_uj"] == pytest.approx((420 + 126 + 216) * 1e-6, rel=1e-14)


@pytest.mark.parametrize("spikes", [np.array(3), np.zeros((3, 2, 2)), np.zeros((1, 4))])
def test_spike_counts_of_another_number_of_inferences_are_refused(design, spikes):
    _, hw, _, _ = design
    with pytest.raises(InputError, match=r"'spike_counts' must be \[inferences, \.\.\.\] "
                       r"with 2 inferences, not shape " + re.escape(str(list(spikes.shape)))):
        energy_per_inference(hw, {**HAND_COUNTERS, "spike_counts": spikes})
    with pytest.raises(InputError, match="'accumulates' has 3 inferences, 'cycles' 2"):
        energy_per_inference(hw, {**HAND_COUNTERS, "accumulates": np.array([1, 2, 3])})
