"""Cycle model: the accelerator's compute cycles for one inference, from its activity.

It counts the sequencer's schedule (:mod:`spinal_hw.core`) state by state, each phase's
cycles taken from the component that runs it (:class:`~spinal_hw.sequencer.Sequencer`, the
feeds of :mod:`spinal_hw.feed`, :class:`~spinal_hw.writeback.WriteBack`), so it must equal
the RTL's ``cycles`` counter exactly; the tests assert that on every vector. The activity
(how many inputs of each layer are active somewhere in the window) is an
:class:`~quantize.golden.Activity`: the golden model's, the worst case or a spike rate.

The AXI shell with external weights (``axi_read_latency`` given): the core's weight port is
served by :class:`~spinal_hw.shell.axi_master.AxiReadMaster`, so a row requested in cycle
``c`` reaches the core in cycle ``c + AxiReadMaster.LATENCY + axi_read_latency``, where
``axi_read_latency`` is the memory's fixed cycles from the AR handshake to the first R beat.
The model then assumes, as the tests' memories (cocotbext-axi's ``AxiRam`` without pause
generators, the generated bench's memory) do:

- every burst address is accepted in the cycle it is offered, and the beats of consecutive
  bursts come back to back (one per cycle, ``RREADY`` is always high); so the burst pattern
  (``ceil(beats_per_row / AXI_MAX_BURST)`` bursts per row, one more across a 4 KiB boundary,
  at most ``beats_per_row`` bursts: one address cycle each) never slows the rows, which
  stay one per ``beats_per_row`` cycles;
- the latency is short enough for the core's row tags and the master's ``AXI_OUTSTANDING``
  to cover the rows in flight (:func:`axi_latency_limit`), so neither throttles requests.

Within these the cycles are :meth:`~spinal_hw.feed.ExternalFeed.cycles` with that latency,
exactly; random read latency or R-channel pauses only add cycles. Without
``axi_read_latency`` (the bare core) the model is unchanged: the port's latency is
``array.external_latency``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quantize.golden import Activity, GoldenResult

from .feed import ExternalFeed, feed_class
from .params import HardwareParams, LayerHW
from .sequencer import Sequencer
from .writeback import WriteBack

__all__ = ["active_rows", "axi_latency_limit", "expected_counters", "issue_cycles",
           "layer_cycle_table", "layer_cycles", "performance", "predict_cycles", "read_ports",
           "weight_row_reads"]


def active_rows(layer: LayerHW, active_inputs: int) -> int:
    """Input rows the broadcast array processes: the input layer is dense, spiking layers
    gated."""
    return layer.n_in if layer.index == 0 else int(active_inputs)


def _row_parallel(hw: HardwareParams, layer: LayerHW) -> bool:
    return hw.array.dataflow == "row_parallel" and layer.index > 0


def _row_counts(hw: HardwareParams, active_inputs: int, nonzero) -> np.ndarray:
    # Without per-step counts, every row is taken to list all active inputs (worst case).
    if nonzero is None:
        return np.full(hw.rows, int(active_inputs))
    return np.asarray(nonzero, dtype=np.int64).reshape(hw.rows)


def issue_cycles(hw: HardwareParams, layer: LayerHW, active_inputs: int,
                 nonzero=None) -> int:
    """Cycles one tile of ``layer`` issues inputs: the input layer's ``n_in``; a spiking
    layer's active inputs (broadcast) or its longest per-step list (row parallel, from the
    per-step non-zero counts ``nonzero[T]``)."""
    if _row_parallel(hw, layer):
        return int(_row_counts(hw, active_inputs, nonzero).max())
    return active_rows(layer, active_inputs)


def weight_row_reads(hw: HardwareParams, layer: LayerHW, active_inputs: int,
                     nonzero=None) -> int:
    """Weight-memory rows one tile of ``layer`` reads (over all read ports): an on-chip
    memory is read on every bit-plane of an input (its address held), the external port
    sends each row once."""
    return _reads(hw, layer, _processed_rows(hw, layer, active_inputs, nonzero))


def _reads(hw: HardwareParams, layer: LayerHW, rows: int):
    # Weight-row reads of ``rows`` processed input rows: a read per plane on chip.
    return rows if hw.external_weights else rows * hw.planes(layer)


def _processed_rows(hw: HardwareParams, layer: LayerHW, active_inputs: int, nonzero) -> int:
    # Input rows one tile of ``layer`` issues into the array, over all rows' lists.
    if _row_parallel(hw, layer):
        return int(_row_counts(hw, active_inputs, nonzero).sum())
    return active_rows(layer, active_inputs)


def read_ports(hw: HardwareParams) -> float:
    """Weight rows the memory delivers per cycle: one, one per row (row parallel), or
    ``1 / beats_per_row`` through the external port."""
    if hw.external_weights:
        return 1 / hw.beats_per_row
    return hw.rows if hw.array.dataflow == "row_parallel" else 1


def axi_latency_limit(hw: HardwareParams) -> int:
    """The longest fixed AXI read latency (AR handshake to first R beat) for which the
    shell's cycles are the model's: the external feed keeps ``external_latency //
    beats_per_row + 3`` rows requested and not yet received, and a row is in flight from its
    request to its last beat, ``AxiReadMaster.LATENCY + latency + beats_per_row - 1``
    cycles, during which ``(that - 1) // beats_per_row + 1`` further rows are requested."""
    from .shell.axi_master import AxiReadMaster

    B = hw.beats_per_row
    return (ExternalFeed.tag_depth(hw.array.external_latency, B) - 1) * B \
        - AxiReadMaster.LATENCY


def _port_latency(hw: HardwareParams, axi_read_latency: int | None) -> int:
    if axi_read_latency is None:
        return hw.array.external_latency
    from .shell.axi_master import AxiReadMaster

    if not hw.external_weights:
        raise ValueError("axi_read_latency: this design's weights are on chip")
    # At least 1: AXI forbids RVALID before the address handshake has completed.
    if not 1 <= axi_read_latency <= axi_latency_limit(hw):
        raise ValueError(f"axi_read_latency: {axi_read_latency} cycles is outside the model "
                         f"(1..{axi_latency_limit(hw)} for array.external_latency "
                         f"{hw.array.external_latency}; the core's row tags would throttle)")
    return AxiReadMaster.LATENCY + axi_read_latency


def layer_cycles(hw: HardwareParams, layer: LayerHW, active_inputs: int,
                 nonzero=None, axi_read_latency: int | None = None) -> int:
    """Compute cycles of one layer with ``active_inputs`` inputs active in the window (and,
    for the row-parallel dataflow, ``nonzero[t]`` inputs non-zero at step ``t``);
    ``axi_read_latency``: in the AXI shell with external weights, the memory's fixed read
    latency (the module's docstring)."""
    n = issue_cycles(hw, layer, active_inputs, nonzero)
    latency = _port_latency(hw, axi_read_latency)
    planes = hw.planes(layer)
    if hw.external_weights:
        # One row request every beats_per_row cycles (or planes, bit-serial), the memory's
        # latency, the operand fetch and the array; nothing to fetch: one cycle.
        acc = ExternalFeed.cycles(n, hw.beats_per_row, latency, planes)
    else:
        acc = n * planes + feed_class(hw).LATENCY
    S = Sequencer
    # Two engines: the front clears, accumulates, waits for the back engine, then feeds
    # the neuron units T steps; the back engine drains the units and writes the tile back
    # while the front accumulates the next tile. Tile k is handed over once its accumulation
    # is done and the back engine is idle: max(TILE + ACC, the back engine's cycles on tile
    # k - 1) after tile k - 1's last step entered the units (nothing waits before tile 0),
    # then LOAD and T steps per column of a unit. Every tile but the last is full, so the
    # tiles cost the same and the schedule sums in closed form (the tile-by-tile schedule is
    # tests/test_cycle_model.py's reference); a 1024-neuron layer of one-column tiles is then
    # one sum, not a thousand steps per vector and design point of `spinal-hw size`.
    front = S.TILE_CYCLES + acc                                   # TILE, ACC
    step = S.LOAD_CYCLES + S.neu_cycles(hw)                       # NEU_WAIT hands over, NEU
    full_back = WriteBack.cycles(hw.array.columns)
    end = (S.LAYER_CYCLES + S.gain_cycles(hw, layer)              # LAYER and GAIN
           + front + (layer.tiles - 1) * max(front, full_back) + layer.tiles * step)
    last_back = WriteBack.cycles(layer.columns_in_tile(layer.tiles - 1, hw.array.columns))
    return end + last_back + S.FLUSH_CYCLES                       # FLUSH, once it is idle


def layer_cycle_table(hw: HardwareParams, active_inputs: np.ndarray,
                      nonzero_inputs: np.ndarray | None = None,
                      axi_read_latency: int | None = None) -> np.ndarray:
    """``cycles[N, layers]`` for ``active_inputs[N, layers]`` (and ``nonzero_inputs[N,
    layers, T]``, needed by the row-parallel dataflow)."""
    active_inputs = np.atleast_2d(active_inputs)
    return np.array([[layer_cycles(hw, layer, row[layer.index],
                                   None if nonzero_inputs is None
                                   else nonzero_inputs[n, layer.index], axi_read_latency)
                      for layer in hw.layers]
                     for n, row in enumerate(active_inputs)], dtype=np.int64)


def predict_cycles(hw: HardwareParams, active_inputs: np.ndarray,
                   nonzero_inputs: np.ndarray | None = None,
                   axi_read_latency: int | None = None) -> np.ndarray:
    """``cycles[N]`` for the golden model's activity (see :func:`layer_cycle_table`)."""
    return layer_cycle_table(hw, active_inputs, nonzero_inputs,
                             axi_read_latency).sum(axis=1)


def performance(hw: HardwareParams, active_inputs: np.ndarray,
                nonzero_inputs: np.ndarray) -> dict[str, Any]:
    """Cycles, roofline bound and utilisation per inference (means over the batch).

    Useful accumulates are non-zero operands x output neurons (x the layer's bit-planes,
    with bit-serial PEs: one cycle of a PE each); the compute bound divides
    them by the PEs, the memory bound is the weight rows read over the read ports (one row
    per port and cycle; :func:`read_ports`). Utilisation is useful accumulates / (PEs x cycles).
    """
    per_layer = layer_cycle_table(hw, active_inputs, nonzero_inputs).astype(np.float64)
    cycles = per_layer.sum(axis=1)
    spiking_cycles = per_layer[:, 1:].sum(axis=1)
    pes = hw.rows * hw.array.columns
    useful = np.zeros(len(cycles))
    rows = np.zeros(len(cycles))
    spiking_useful = np.zeros(len(cycles))
    for layer in hw.layers:
        reads = np.array([weight_row_reads(hw, layer, a, nz) for a, nz in
                          zip(active_inputs[:, layer.index], nonzero_inputs[:, layer.index],
                              strict=True)])
        u = nonzero_inputs[:, layer.index].sum(axis=-1) * layer.n_out * hw.planes(layer)
        useful += u
        rows += reads * layer.tiles
        if layer.index > 0:
            spiking_useful += u
    bound = np.maximum(useful / pes, rows / read_ports(hw))
    return {
        "pes": pes,
        "cycles_mean": float(cycles.mean()), "cycles_max": int(cycles.max()),
        "roofline_cycles_mean": float(bound.mean()),
        "cycles_over_roofline": float((cycles / bound).mean()),
        "utilisation": float((useful / (pes * cycles)).mean()),
        "utilisation_spiking_layers": float((spiking_useful / (pes * spiking_cycles)).mean()),
        "latency_ms_at_clock": float(cycles.mean() / (hw.array.clock_mhz * 1e3)),
        "clock_mhz": hw.array.clock_mhz,
    }


def expected_counters(hw: HardwareParams, activity: Activity | GoldenResult,
                      axi_read_latency: int | None = None) -> dict[str, np.ndarray]:
    """The RTL's event counters predicted from the network's activity (an
    :class:`~quantize.golden.Activity`; a ``GoldenResult`` stands for its own);
    ``axi_read_latency``: the AXI shell's memory latency with external weights (the
    module's docstring; only ``cycles`` depends on it).

    One weight row is read per processed input row and tile (per bit-plane, from an on-chip
    memory with bit-serial PEs); useful accumulates are non-zero operands x the layer's
    neurons (x its bit-planes: the cycles a PE adds or holds for them); skipped inputs are
    the rows the spike detector kept out, per tile.
    """
    if isinstance(activity, GoldenResult):
        activity = activity.activity
    active, nonzero = activity.active_inputs, activity.nonzero_inputs
    out: dict[str, np.ndarray] = {
        "cycles": predict_cycles(hw, active, nonzero, axi_read_latency),
        "weight_reads": np.zeros(len(active), dtype=np.int64),
        "accumulates": np.zeros(len(active), dtype=np.int64),
        "skipped_inputs": np.zeros(len(active), dtype=np.int64),
    }
    for layer in hw.layers:
        k = layer.index
        rows = np.array([_processed_rows(hw, layer, a, nz) for a, nz in
                         zip(active[:, k], nonzero[:, k], strict=True)])
        out["weight_reads"] += _reads(hw, layer, rows) * layer.tiles
        out["accumulates"] += nonzero[:, k].sum(axis=-1) * layer.n_out * hw.planes(layer)
        slots = layer.n_in * (hw.rows if _row_parallel(hw, layer) else 1)
        out["skipped_inputs"] += (slots - rows) * layer.tiles
    out["spike_counts"] = activity.spike_counts
    return out
