"""The cycle model's roofline figures (``performance``, ``read_ports``) by definition.

The cycles themselves are held to the RTL counters elsewhere (tests/test_accelerators.py,
tests/test_core.py); here the bound and utilisation built on them are recomputed by hand
from the docstrings: useful accumulates are non-zero operands x output neurons, the memory
bound is the weight rows read over the read ports, utilisation is useful / (PEs x cycles).
"""

from __future__ import annotations

import numpy as np
import pytest

from quantize.golden import Activity, GoldenModel
from quantize.latents import synthetic_latents
from sim.amaranth_backend import run_amaranth
from spinal_hw.config import ArrayConfig, NetworkConfig
from spinal_hw.cycle_model import (
    expected_counters,
    issue_cycles,
    layer_cycle_table,
    layer_cycles,
    performance,
    predict_cycles,
    read_ports,
    weight_row_reads,
)
from spinal_hw.params import HardwareParams

from .conftest import quantised

# Four inferences (not three: the window has three steps, so a sum over the wrong axis
# cannot broadcast back by accident), each with its own activity.
N = 4


@pytest.fixture(scope="module")
def artifact():
    net = NetworkConfig(d_in=6, hidden=9, blocks=1, integrator=5, d_out=3, timesteps=3)
    return quantised(net, 11)[1]


def designs(artifact):
    """Broadcast, row parallel and external-weight designs of one artifact."""
    return {
        "broadcast": HardwareParams.from_artifact(artifact, ArrayConfig(columns=4)),
        "row_parallel": HardwareParams.from_artifact(
            artifact, ArrayConfig(columns=4, dataflow="row_parallel", clock_mhz=50.0)),
        "external": HardwareParams.from_artifact(artifact, ArrayConfig(
            columns=4, weight_budget_kbit=0, external_bus_bits=16, external_latency=4)),
    }


def activity(hw, seed=3):
    """``active[N, layers]`` and ``nonzero[N, layers, T]`` as the golden model reports them:
    the input layer dense, a spiking layer's per-step counts at most its active
    inputs."""
    rng = np.random.default_rng(seed)
    layers, T = len(hw.layers), hw.rows
    active = np.zeros((N, layers), dtype=np.int64)
    nonzero = np.zeros((N, layers, T), dtype=np.int64)
    for layer in hw.layers:
        k = layer.index
        if k == 0:
            active[:, 0] = layer.n_in
            nonzero[:, 0] = rng.integers(layer.n_in // 2, layer.n_in + 1, (N, T))
            continue
        active[:, k] = rng.integers(1, layer.n_in + 1, N)
        # inputs that spike at different steps: the longest per-step list can be shorter
        # than the window's active list
        nonzero[:, k] = rng.integers(0, active[:, k, None] + 1, (N, T))
    return active, nonzero


def test_read_ports_are_one_one_per_row_or_a_fraction_through_the_external_port(artifact):
    d = designs(artifact)
    assert d["broadcast"].rows == 3
    assert read_ports(d["broadcast"]) == 1
    assert read_ports(d["row_parallel"]) == 3
    ext = d["external"]
    # 4 columns x the weight bits over a 16-bit bus
    beats = -(-4 * ext.num.weight_bits // 16)
    assert ext.beats_per_row == beats > 1
    assert read_ports(ext) == pytest.approx(1 / beats)


@pytest.mark.parametrize("name", ["broadcast", "row_parallel", "external"])
def test_performance_is_the_roofline_of_its_definition(artifact, name):
    hw = designs(artifact)[name]
    active, nonzero = activity(hw)
    T, pes = hw.rows, hw.rows * hw.array.columns
    row_parallel = hw.array.dataflow == "row_parallel"
    cycles = np.zeros(N)
    spiking_cycles = np.zeros(N)
    useful = np.zeros(N)
    spiking_useful = np.zeros(N)
    rows = np.zeros(N)
    for n in range(N):
        for layer in hw.layers:
            k = layer.index
            c = layer_cycles(hw, layer, int(active[n, k]), nonzero[n, k])
            u = int(nonzero[n, k].sum()) * layer.n_out
            if k == 0:
                reads = layer.n_in
            else:
                reads = int(nonzero[n, k].sum()) if row_parallel else int(active[n, k])
                spiking_cycles[n] += c
                spiking_useful[n] += u
            cycles[n] += c
            useful[n] += u
            rows[n] += reads * layer.tiles
    ports = {"broadcast": 1, "row_parallel": T, "external": 1 / hw.beats_per_row}[name]
    bound = np.maximum(useful / pes, rows / ports)
    expected = {
        "pes": pes,
        "cycles_mean": cycles.mean(),
        "cycles_max": int(cycles.max()),
        "roofline_cycles_mean": bound.mean(),
        "cycles_over_roofline": (cycles / bound).mean(),
        "utilisation": (useful / (pes * cycles)).mean(),
        "utilisation_spiking_layers": (spiking_useful / (pes * spiking_cycles)).mean(),
        "latency_ms_at_clock": cycles.mean() / (hw.array.clock_mhz * 1000),
        "clock_mhz": hw.array.clock_mhz,
    }
    got = performance(hw, active, nonzero)
    assert set(got) == set(expected)
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-12), key
    # the figures differ from inference to inference: a mean is not a max or a sum
    assert cycles.min() < cycles.max() and 0 < got["utilisation"] < 1
    if row_parallel:
        # the per-step counts matter: the worst case (every row lists every active input)
        # reads more rows and takes more cycles
        worst = performance(hw, active, np.repeat(active[:, :, None], T, axis=2))
        assert worst["cycles_mean"] > got["cycles_mean"]
        assert worst["roofline_cycles_mean"] >= got["roofline_cycles_mean"]


def test_row_parallel_without_per_step_counts_takes_every_row_to_list_every_input(artifact):
    # The worst case of layer_cycles' docstring: nonzero=None reads as [active] * T.
    hw = designs(artifact)["row_parallel"]
    for layer in hw.layers[1:]:
        for active in (1, layer.n_in):
            worst = np.full(hw.rows, active)
            assert layer_cycles(hw, layer, active) == layer_cycles(hw, layer, active, worst)
            assert weight_row_reads(hw, layer, active) == hw.rows * active


def test_expected_counters_are_integer_counts(artifact):
    # Event counters, as the RTL reports them: integers, not floats that happen to be whole.
    hw = designs(artifact)["broadcast"]
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(synthetic_latents(5, 3, 6, 2))
    counters = expected_counters(hw, golden(xq))
    for name in ("cycles", "weight_reads", "accumulates", "skipped_inputs"):
        assert counters[name].dtype == np.int64, name
        assert counters[name].shape == (5,) and (counters[name] > 0).all(), name


def test_the_input_layer_is_dense_and_the_counts_default_to_the_worst_case(artifact):
    # The input layer issues all n_in words whatever the activity says (active_rows); the
    # table without per-step counts is the table of the worst case (every step lists every
    # active input), for both dataflows.
    for name in ("broadcast", "row_parallel"):
        hw = designs(artifact)[name]
        first = hw.layers[0]
        assert layer_cycles(hw, first, 1) == layer_cycles(hw, first, first.n_in)
        active, _ = activity(hw)
        worst = np.repeat(active[:, :, None], hw.rows, axis=2)
        np.testing.assert_array_equal(predict_cycles(hw, active),
                                      predict_cycles(hw, active, worst))


def test_an_external_layer_with_nothing_to_fetch_takes_the_rtl_cycles(artifact):
    # An input under which a spiking layer sees no spike at all, so the external port
    # fetches nothing there (one cycle, layer_cycles); the RTL's counters are the oracle.
    hw = designs(artifact)["external"]
    golden = GoldenModel(artifact)
    rng = np.random.default_rng(0)
    for _ in range(400):
        xq = rng.integers(-128, 128, (1, hw.rows, hw.layers[0].n_in))
        ref = golden(xq)
        if any((r.active_inputs == 0).all() for r in ref.layers[1:]):
            break
    else:
        pytest.fail("no input silences a spiking layer")
    run = run_amaranth(hw, xq)
    np.testing.assert_array_equal(run.counters["cycles"], expected_counters(hw, ref)["cycles"])


def _ext(artifact, **kw):
    return HardwareParams.from_artifact(artifact, ArrayConfig(
        columns=4, weight_budget_kbit=0, **{"external_bus_bits": 16, "external_latency": 4,
                                            **kw}))


@pytest.mark.parametrize("bus, latency", [(16, 4), (8, 6), (64, 9)])
def test_the_axi_shell_model_is_the_bare_port_with_the_masters_cycle_added(artifact, bus,
                                                                          latency):
    """With ``axi_read_latency`` the port's latency is AxiReadMaster.LATENCY + it: at
    ``external_latency - LATENCY`` the shell's cycles are the bare core's, and each further
    cycle of memory latency costs at most one cycle per tile that fetches (the bare model
    unchanged without it)."""
    from spinal_hw.cycle_model import axi_latency_limit
    from spinal_hw.shell.axi_master import AxiReadMaster

    hw = _ext(artifact, external_bus_bits=bus, external_latency=latency)
    active, nonzero = activity(hw)
    bare = predict_cycles(hw, active, nonzero)
    same = predict_cycles(hw, active, nonzero, latency - AxiReadMaster.LATENCY)
    np.testing.assert_array_equal(bare, same)
    fetching = np.array([sum(layer.tiles for layer in hw.layers
                             if (layer.index == 0 or row[layer.index] > 0)) for row in active])
    lo = predict_cycles(hw, active, nonzero, 1)
    hi = predict_cycles(hw, active, nonzero, axi_latency_limit(hw))
    # A tile's ACC phase may hide behind the back engine's write-back: at most that much.
    assert np.all(hi >= lo) and np.all(hi - lo <= (axi_latency_limit(hw) - 1) * fetching)
    assert np.any(hi - lo > 0)


def test_an_axi_latency_outside_the_model_is_refused(artifact):
    from spinal_hw.cycle_model import axi_latency_limit

    hw = _ext(artifact)
    active, nonzero = activity(hw)
    # 16-bit bus, 4 x 8-bit weights: two beats a row; latency 4 -> (4 // 2 + 2) * 2 - 1.
    assert axi_latency_limit(hw) == 7
    for bad in (0, 8):
        with pytest.raises(ValueError, match=f"axi_read_latency: {bad} cycles is outside"):
            predict_cycles(hw, active, nonzero, bad)
    with pytest.raises(ValueError, match="weights are on chip"):
        predict_cycles(designs(artifact)["broadcast"], active, nonzero, 2)


# -- bit-serial PEs (array.pe: bit_serial) --------------------------------------------------


@pytest.fixture(scope="module")
def residual_artifact():
    """Two residual blocks: counts of up to 3 spikes (``count_bits`` 2) beside spikes."""
    net = NetworkConfig(d_in=6, hidden=9, blocks=2, integrator=5, d_out=3, timesteps=3,
                        residual=True, layer_norm=True)
    return quantised(net, 12)[1]


def _pair(artifact, **array):
    """The multiplying and the bit-serial design of one network and array."""
    return (HardwareParams.from_artifact(artifact, ArrayConfig(**array)),
            HardwareParams.from_artifact(artifact, ArrayConfig(pe="bit_serial", **array)))


def _sources(hw):
    return {layer.q.source for layer in hw.layers}


@pytest.mark.parametrize("dataflow", ["broadcast", "row_parallel"])
def test_bit_serial_acc_takes_planes_cycles_per_input_of_multi_bit_layers_only(
        residual_artifact, dataflow):
    # One tile a layer (16 columns): no ACC phase hides behind a write-back, so a layer's
    # cycles exceed the multiplying design's by exactly its issued inputs x (planes - 1).
    mult, bs = _pair(residual_artifact, columns=16, dataflow=dataflow)
    assert all(layer.tiles == 1 for layer in bs.layers)
    assert _sources(bs) == {"input", "spikes", "counts"}
    extra_planes = {"input": bs.num.input_bits - 1, "counts": bs.count_bits - 1, "spikes": 0}
    assert extra_planes["input"] == 7 and extra_planes["counts"] == 1
    active, nonzero = activity(bs)
    for n in range(N):
        for layer in bs.layers:
            k = layer.index
            if k == 0:
                issued = layer.n_in
            elif dataflow == "row_parallel":
                issued = int(nonzero[n, k].max())
            else:
                issued = int(active[n, k])
            got = layer_cycles(bs, layer, int(active[n, k]), nonzero[n, k])
            want = layer_cycles(mult, layer, int(active[n, k]), nonzero[n, k])
            assert got - want == issued * extra_planes[layer.q.source], (n, k)
    # Several tiles: later tiles' ACC may overlap the write-back, but spikes stay as they were
    # and the multi-bit layers take longer.
    mult, bs = _pair(residual_artifact, columns=2, dataflow=dataflow)
    table_m = layer_cycle_table(mult, active, nonzero)
    table_b = layer_cycle_table(bs, active, nonzero)
    for layer in bs.layers:
        k, source = layer.index, layer.q.source
        if source == "spikes":
            np.testing.assert_array_equal(table_b[:, k], table_m[:, k])
        elif source == "input" or (active[:, k] > 0).all():
            assert (table_b[:, k] > table_m[:, k]).all(), k


def _external_feed_cycles(n, B, latency, planes):
    """``ExternalFeed``'s ACC cycles event by event: the port starts a request once the
    previous one has taken its B beats and the array can take the row when its beats are
    in (a row occupies the array ``planes`` cycles); row k's beats arrive ``latency`` cycles
    after its request, one a cycle; a row enters the array once its last beat is in and the
    row before has had its planes; the phase ends OVERHEAD cycles after the last plane."""
    if n == 0:
        return 1
    from spinal_hw.feed import ExternalFeed

    request = free = 0
    for _ in range(n):
        arrived = request + latency + B - 1
        start = max(arrived, free)
        free = start + planes
        # The next request: after this one's beats, and not before the array can hold it.
        request += max(B, planes)
    return free + ExternalFeed.OVERHEAD


@pytest.mark.parametrize("B", [1, 3, 8])
@pytest.mark.parametrize("planes", [1, 2, 3, 8])
def test_external_feed_cycles_match_an_event_by_event_derivation(B, planes):
    from spinal_hw.feed import ExternalFeed

    for latency in (2, 5, 9):
        for n in (0, 1, 2, 7):
            assert ExternalFeed.cycles(n, B, latency, planes) == \
                _external_feed_cycles(n, B, latency, planes), (n, B, latency, planes)
    # Planes at or under the beats: every row only adds its extra planes at the end.
    if planes <= B:
        assert ExternalFeed.cycles(7, B, 5, planes) == ExternalFeed.cycles(7, B, 5) + planes - 1
    else:
        # Above: the planes pace the requests, one row every `planes` cycles.
        assert (ExternalFeed.cycles(8, B, 5, planes) - ExternalFeed.cycles(7, B, 5, planes)
                == planes)


@pytest.mark.parametrize("placement", ["broadcast", "row_parallel", "external"])
def test_bit_serial_counters_scale_by_planes_as_documented(residual_artifact, placement):
    """On chip a weight row is read on every plane of its input and the useful accumulates
    are non-zero operands x neurons x planes; through the external port each row comes
    once. Skipped inputs do not depend on the PEs."""
    array = {"broadcast": {"columns": 4},
             "row_parallel": {"columns": 4, "dataflow": "row_parallel"},
             "external": {"columns": 4, "weight_budget_kbit": 0, "external_bus_bits": 16,
                          "external_latency": 4}}[placement]
    mult, bs = _pair(residual_artifact, **array)
    assert bs.external_weights == (placement == "external")
    golden = GoldenModel(residual_artifact)
    xq, _ = golden.quantize_input(synthetic_latents(N, 3, 6, 5))
    ref = golden(xq)
    act = ref.activity
    planes = {"input": bs.num.input_bits, "counts": bs.count_bits, "spikes": 1}
    reads = np.zeros(N, dtype=np.int64)
    accumulates = np.zeros(N, dtype=np.int64)
    for layer in bs.layers:
        k, p = layer.index, planes[layer.q.source]
        nz = act.nonzero_inputs[:, k]
        if k == 0:
            rows = np.full(N, layer.n_in)
        elif placement == "row_parallel":
            rows = nz.sum(axis=-1)
        else:
            rows = act.active_inputs[:, k]
        reads += rows * layer.tiles * (1 if placement == "external" else p)
        accumulates += nz.sum(axis=-1) * layer.n_out * p
    got, base = expected_counters(bs, ref), expected_counters(mult, ref)
    np.testing.assert_array_equal(got["weight_reads"], reads)
    np.testing.assert_array_equal(got["accumulates"], accumulates)
    np.testing.assert_array_equal(got["skipped_inputs"], base["skipped_inputs"])
    np.testing.assert_array_equal(got["spike_counts"], base["spike_counts"])
    if placement == "external":
        np.testing.assert_array_equal(got["weight_reads"], base["weight_reads"])
    else:
        assert (got["weight_reads"] > base["weight_reads"]).all()
    assert (got["accumulates"] > base["accumulates"]).all()
    assert (got["cycles"] > base["cycles"]).all()
    # The counts layers took counts of more than one bit somewhere: the planes matter.
    counts = [layer.index for layer in bs.layers if layer.q.source == "counts"]
    assert counts and act.nonzero_inputs[:, counts].sum() > 0


# -- the counters and the roofline of one hand-written activity ------------------------------

# One inference of the module's network (lif_in 6 -> 9, the block 9 -> 9, li_out 9 -> 3; T =
# 3; four columns: 3, 3 and 1 tiles): the input layer dense, the block's input active on 4
# rows in the window (2, 4, 1 non-zero a step), li_out's on 7 (7, 0, 3).
HAND = Activity(active_inputs=np.array([[6, 4, 7]]),
                nonzero_inputs=np.array([[[6, 5, 6], [2, 4, 1], [7, 0, 3]]]),
                spike_counts=np.array([[[1, 2, 3], [4, 5, 6]]]))


@pytest.mark.parametrize("name, pe, reads, accumulates, skipped", [
    # broadcast: a row read per active input and tile: 6 x 3 + 4 x 3 + 7 x 1 = 37; the
    # detector keeps out (9 - 4) x 3 + (9 - 7) x 1 = 17 (nothing of the dense input layer)
    ("broadcast", "multiply", 37, 17 * 9 + 7 * 9 + 10 * 3, 17),
    # row parallel: every step's row lists its own non-zero inputs, of 9 x 3 slots a tile:
    # reads 18 + 7 x 3 + 10 x 1 = 49, kept out (27 - 7) x 3 + (27 - 10) x 1 = 77
    ("row_parallel", "multiply", 49, 17 * 9 + 7 * 9 + 10 * 3, 77),
    # bit-serial on chip: the 8-bit input words take 8 planes (their rows read on each),
    # spikes one: reads 6 x 8 x 3 + 12 + 7 = 163, accumulates 153 x 8 + 63 + 30
    ("broadcast", "bit_serial", 163, 17 * 9 * 8 + 7 * 9 + 10 * 3, 17),
])
def test_counters_of_a_hand_written_activity(artifact, name, pe, reads, accumulates, skipped):
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, dataflow=name, pe=pe))
    assert [(q.n_in, q.n_out, q.tiles, hw.planes(q)) for q in hw.layers] == \
        [(6, 9, 3, 8 if pe == "bit_serial" else 1), (9, 9, 3, 1), (9, 3, 1, 1)]
    got = expected_counters(hw, HAND)
    assert got["weight_reads"].tolist() == [reads]
    assert got["accumulates"].tolist() == [accumulates]
    assert got["skipped_inputs"].tolist() == [skipped]
    assert got["spike_counts"].tolist() == HAND.spike_counts.tolist()


def test_a_bit_serial_rooflines_useful_work_counts_every_plane(artifact):
    # Useful accumulates of a bit-serial design are its counted plane cycles: 17 x 9 x 8 +
    # 7 x 9 + 10 x 3 = 1317 on 3 x 4 PEs; the memory bound is its 163 on-chip row reads
    # (one port), above 1317 / 12.
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=4, pe="bit_serial"))
    cycles = sum(layer_cycles(hw, q, int(HAND.active_inputs[0, q.index]),
                              HAND.nonzero_inputs[0, q.index]) for q in hw.layers)
    spiking = sum(layer_cycles(hw, q, int(HAND.active_inputs[0, q.index]),
                               HAND.nonzero_inputs[0, q.index]) for q in hw.layers[1:])
    got = performance(hw, HAND.active_inputs, HAND.nonzero_inputs)
    assert got["pes"] == 12
    assert got["roofline_cycles_mean"] == 163
    assert got["utilisation"] == pytest.approx(1317 / (12 * cycles), rel=1e-12)
    assert got["utilisation_spiking_layers"] == pytest.approx((63 + 30) / (12 * spiking),
                                                              rel=1e-12)
    assert got["cycles_over_roofline"] == pytest.approx(cycles / 163, rel=1e-12)


def test_cycle_figures_are_python_integers(artifact):
    # What the JSON reports carry: whole numbers written as such (1234, not 1234.0 or a
    # numpy scalar), for either dataflow, from the numpy counts layer_cycle_table passes.
    for name in ("broadcast", "row_parallel"):
        hw = designs(artifact)[name]
        active, nonzero = activity(hw)
        got = performance(hw, active, nonzero)
        assert type(got["cycles_max"]) is int
        assert got["cycles_max"] == int(layer_cycle_table(hw, active, nonzero).sum(1).max())
        for q in hw.layers:
            a, nz = active[0, q.index], nonzero[0, q.index]
            assert isinstance(a, np.int64)
            assert type(issue_cycles(hw, q, a, nz)) is int, (name, q.index)
            assert type(weight_row_reads(hw, q, a, nz)) is int, (name, q.index)
            assert type(layer_cycles(hw, q, a, nz)) is int, (name, q.index)


def test_activities_of_different_lengths_are_refused(artifact):
    # One more inference of per-step counts than of active inputs is a caller's slip, not
    # an inference to drop.
    hw = designs(artifact)["broadcast"]
    active, nonzero = activity(hw)
    longer = np.concatenate([nonzero, nonzero[:1]])
    with pytest.raises(ValueError, match="zip"):
        performance(hw, active, longer)
    with pytest.raises(ValueError, match="zip"):
        expected_counters(hw, Activity(active, longer, np.zeros((N + 1, 2, hw.rows))))


def _tile_by_tile(hw, layer, active_inputs, nonzero=None):
    """:func:`layer_cycles` as the sequencer runs it, a tile at a time: tile k's
    accumulation starts when tile k - 1 has entered the neuron units and is handed over
    once it is done and the back engine has written tile k - 1 back."""
    from spinal_hw.feed import ExternalFeed, feed_class
    from spinal_hw.sequencer import Sequencer as S
    from spinal_hw.writeback import WriteBack

    n = issue_cycles(hw, layer, active_inputs, nonzero)
    if hw.external_weights:
        acc = ExternalFeed.cycles(n, hw.beats_per_row, hw.array.external_latency,
                                  hw.planes(layer))
    else:
        acc = n * hw.planes(layer) + feed_class(hw).LATENCY
    start = S.LAYER_CYCLES + S.gain_cycles(hw, layer)
    end = back = None
    for k in range(layer.tiles):
        acc_done = start + S.TILE_CYCLES + acc
        take = acc_done if end is None else max(acc_done, end + back)
        end = take + S.LOAD_CYCLES + S.neu_cycles(hw)
        back = WriteBack.cycles(layer.columns_in_tile(k, hw.array.columns))
        start = end
    return end + back + S.FLUSH_CYCLES


@pytest.mark.parametrize("columns", [1, 2, 3, 4, 5, 8, 9])
@pytest.mark.parametrize("array", [{}, {"neuron_share": 2}, {"dataflow": "row_parallel"},
                                   {"weight_budget_kbit": 0, "external_bus_bits": 8},
                                   {"pe": "bit_serial"}])
def test_the_closed_form_schedule_is_the_sequencers_tile_by_tile(artifact, columns, array):
    """Full tiles and a part-full last one, one tile and nine, an accumulation shorter and
    longer than a write-back: the sum in closed form is the schedule, cycle for cycle."""
    share = array.get("neuron_share", 1)
    hw = HardwareParams.from_artifact(artifact, ArrayConfig(columns=columns * share, **array))
    for layer in hw.layers:
        for a in range(layer.n_in + 1) if layer.index else [layer.n_in]:
            nz = np.minimum(np.arange(hw.rows), a)
            assert layer_cycles(hw, layer, a, nz) == _tile_by_tile(hw, layer, a, nz), \
                (layer.index, a)
