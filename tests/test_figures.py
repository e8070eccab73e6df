"""bench/figures.py's committed figures (bench/results/figures.json) agree with themselves.

Nothing is synthesised here: the per-PE and per-column figures, the useful accumulates per
DSP per cycle and the latencies are re-derived from the totals, the blocks and the cycles the
file records, and the upstream designs' cells must be those of bench/results/upstream.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import figures  # noqa: E402

DATA = json.loads(figures.RESULTS.read_text())
DESIGNS = DATA["designs"]


def close(a, b, digits=4):
    return a is not None and abs(a - b) <= 0.5 * 10 ** -digits + 1e-9


@pytest.mark.parametrize("name", list(DESIGNS))
def test_per_pe_and_per_column_figures_divide_the_totals(name):
    d = DESIGNS[name]
    assert d["pes"] == d["rows"] * d["columns"]
    assert d["neuron_units"] == d["columns"] // d["array"]["neuron_share"]
    assert d["total"] == {r: d["synthesis"][figures.FAMILY]["total"][r]
                          for r in figures.RESOURCES}
    assert d["pe_array"] == {r: d["synthesis"][figures.FAMILY]["blocks"]["pe_array"][r]
                             for r in figures.RESOURCES}
    for r in figures.RESOURCES:
        assert close(d["per_pe"][r], d["total"][r] / d["pes"])
        assert close(d["per_column"][r], d["total"][r] / d["columns"])
        assert close(d["beyond_pes_per_column"][r],
                     (d["total"][r] - d["pe_array"][r]) / d["columns"])


@pytest.mark.parametrize("name", list(DESIGNS))
def test_accumulates_per_dsp_and_latencies_follow_from_the_cycles(name):
    d = DESIGNS[name]
    assert 0 < d["useful_accumulates"] <= d["pes"] * d["cycles"]
    assert close(d["useful_per_dsp_cycle"], d["useful_accumulates"]
                 / (d["total"]["dsp"] * d["cycles"]))
    assert close(d["useful_per_pe_cycle"], d["useful_accumulates"] / (d["pes"] * d["cycles"]))
    assert close(d["latency_ms"], d["cycles"] / (d["clock_mhz"] * 1e3))
    assert close(sum(d["energy_breakdown_uj"].values()), d["energy_uj"], 2)
    if d["fmax_mhz"] is None:
        assert d["latency_ms_at_fmax"] is None and d["energy_uj_at_fmax"] is None
    else:
        assert close(d["latency_ms_at_fmax"], d["cycles"] / (d["fmax_mhz"] * 1e3))
        # Only static energy scales with the clock: a faster clock costs less of it.
        assert (d["fmax_mhz"] > d["clock_mhz"]) == (d["energy_uj_at_fmax"] < d["energy_uj"])


def test_compact_designs_are_before_and_after_with_the_same_columns():
    compact = {n: d for n, d in DESIGNS.items() if d["topology"] == "compact"}
    assert {n: d["role"] for n, d in compact.items()} == {
        n: role for n, (role, _) in figures.COMPACT.items()}
    assert {d["columns"] for d in compact.values()} == {16}
    for d in compact.values():
        pnr = d["place_and_route"]
        assert pnr["device"] == figures.DEVICE
        assert pnr["fits"] == (d["fmax_mhz"] is not None)
    # The shared units cost cycles (neuron_share x T per tile), never save them.
    before, after = (compact[n] for n in figures.COMPACT)
    assert after["neuron_units"] < before["neuron_units"]
    assert after["cycles"] > before["cycles"]


def test_upstream_designs_carry_the_cells_of_upstream_json():
    upstream = {n: d for n, d in DESIGNS.items() if d["topology"] == "upstream"}
    if not upstream:
        pytest.fail("bench/results/figures.json holds no upstream design")
    recorded = json.loads(figures.UPSTREAM.read_text())["designs"]
    for name, d in upstream.items():
        assert d["total"] == {r: recorded[name]["synthesis"]["total"][r]
                              for r in figures.RESOURCES}
        assert d["cycles"] == recorded[name]["cycles"]
        assert (d["role"] == "before") == (name == figures.UPSTREAM_BEFORE)
        assert d["role"] in ("before", "after", "candidate")
    assert [d["role"] for d in upstream.values()].count("after") <= 1


def test_table_renders_every_design():
    text = figures.table(DATA)
    for name in DESIGNS:
        assert f" {name} |" in text
