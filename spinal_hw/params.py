"""Hardware parameters derived from one artifact and its config (no parameter is restated).

:class:`HardwareParams` is what the generator elaborates and what the cycle model and the
reports read: widths are the maxima over layers of the artifact's lossless widths, memory
layouts follow from the array shape, and every check that can refuse a design runs here,
before any Verilog is written.
"""

from __future__ import annotations

from dataclasses import dataclass

from quantize.artifact import Artifact, LayerQ
from spinal_hw.config import ArrayConfig, ceil_log2
from spinal_hw.errors import ConfigError

__all__ = ["HardwareParams", "LayerHW"]


@dataclass(frozen=True)
class LayerHW:
    """One layer as the sequencer runs it.

    ``weight_base`` is the first row of the layer in the weight memory (one row holds the
    ``columns`` weights of one tile for one input: row ``weight_base + tile * n_in + j``);
    ``const_base`` the first row of its per-neuron constants (one row per tile).
    """

    index: int
    q: LayerQ
    tiles: int
    weight_base: int
    const_base: int
    gain_base: int

    @property
    def n_in(self) -> int:
        return self.q.n_in

    @property
    def n_out(self) -> int:
        return self.q.n_out

    def columns_in_tile(self, tile: int, columns: int) -> int:
        return min(columns, self.n_out - tile * columns)


@dataclass(frozen=True)
class HardwareParams:
    """Everything the generator needs, derived from an :class:`Artifact`.

    Attributes
    ----------
    rows : int
        Time steps of the window (``network.timesteps``): one PE row each.
    columns : int
        Neuron columns (``array.columns``).
    layers : tuple of LayerHW
        The layers in network order.
    """

    artifact: Artifact
    array: ArrayConfig
    rows: int
    layers: tuple[LayerHW, ...]

    @classmethod
    def from_artifact(cls, artifact: Artifact, array: ArrayConfig | None = None
                      ) -> HardwareParams:
        array = array or artifact.config.array
        rows = artifact.config.network.timesteps
        layers = []
        wbase = cbase = gbase = 0
        for k, q in enumerate(artifact.layers):
            tiles = -(-q.n_out // array.columns)
            layers.append(LayerHW(k, q, tiles, wbase, cbase, gbase))
            wbase += tiles * q.n_in
            cbase += tiles
            gbase += q.gain_table.size
        hw = cls(artifact=artifact, array=array, rows=rows, layers=tuple(layers))
        hw._check()
        return hw

    def _check(self) -> None:
        if self.net.persistent_state:
            raise ConfigError("network.persistent_state: the generator keeps no membrane "
                              "memory between inferences yet; set it to false")
        if self.external_weights and self.array.dataflow == "row_parallel":
            raise ConfigError(
                f"array.weight_budget_kbit: the weights ({self.weight_bits_total} bits) exceed "
                f"the on-chip budget, and array.dataflow row_parallel needs them on chip "
                f"(one read port per row); raise the budget or use the broadcast dataflow")
        sources = {layer.q.source for layer in self.layers}
        if "counts" in sources and self.count_bits > self.num.input_bits - 1:
            raise ConfigError(
                f"numerics.input_bits ({self.num.input_bits}) must hold a residual spike count "
                f"of {self.count_bits} bits as a signed PE operand")

    # -- formats --------------------------------------------------------------------------
    @property
    def num(self):
        return self.artifact.config.numerics

    @property
    def net(self):
        return self.artifact.config.network

    @property
    def count_bits(self) -> int:
        """Unsigned width of a residual spike count (``blocks + 1`` at most)."""
        return max(1, (self.net.blocks + 1).bit_length())

    @property
    def operand_bits(self) -> int:
        """Signed width of a PE's input operand (an input word, a spike, a count)."""
        return self.num.input_bits

    @property
    def bit_serial(self) -> bool:
        """Whether the PEs only add, one bit-plane of the operand per cycle (``array.pe``)."""
        return self.array.pe == "bit_serial"

    def planes(self, layer: LayerHW) -> int:
        """Cycles one input of ``layer`` occupies the array: 1 with multiplying PEs and for
        spikes; with bit-serial PEs, the operand's bits (``input_bits`` for the input words,
        whose top plane subtracts, ``count_bits`` for residual counts)."""
        if not self.bit_serial:
            return 1
        return {"input": self.num.input_bits, "counts": self.count_bits}.get(layer.q.source, 1)

    @property
    def max_planes(self) -> int:
        return max(self.planes(layer) for layer in self.layers)

    @property
    def array_weight_bits(self) -> int:
        """Signed width of the weights the PE array adds: ``weight_bits``; with bit-serial
        PEs a weight shifted by up to ``max_planes - 1`` bits and negated (the input words'
        sign plane)."""
        return self.num.weight_bits + (self.max_planes if self.bit_serial else 0)

    @property
    def neuron_units(self) -> int:
        """Neuron units: one per ``array.neuron_share`` columns."""
        return self.array.columns // self.array.neuron_share

    @property
    def acc_bits(self) -> int:
        return max(layer.q.acc_bits for layer in self.layers)

    @property
    def d_bits(self) -> int:
        return max(layer.q.d_bits for layer in self.layers)

    @property
    def p_bits(self) -> int:
        return max(layer.q.p_bits for layer in self.layers)

    @property
    def max_width(self) -> int:
        return max(max(layer.n_in, layer.n_out) for layer in self.layers)

    @property
    def index_bits(self) -> int:
        return max(1, ceil_log2(self.max_width + 1))

    @property
    def spike_layers(self) -> tuple[LayerHW, ...]:
        return tuple(layer for layer in self.layers if layer.q.kind == "lif")

    @property
    def has_counts_layers(self) -> bool:
        """Whether a layer takes residual spike counts (several planes when bit-serial)."""
        return any(layer.q.source == "counts" for layer in self.layers)

    @property
    def counts_norm_layers(self) -> tuple[LayerHW, ...]:
        return tuple(layer for layer in self.layers
                     if layer.q.norm and layer.q.source == "counts")

    @property
    def gain_root_bits(self) -> int:
        """Width of the gain unit's square-root argument (residual LayerNorm layers)."""
        layers = self.counts_norm_layers
        if not layers:
            return 0
        root = max(layer.n_in for layer in layers) ** 2 * (2 ** self.count_bits - 1) ** 2
        return (root << 2 * self.num.rsqrt_frac_bits).bit_length() + 1

    @property
    def gain_num_bits(self) -> int:
        """Width of the gain unit's dividend ``2^(shift + F) + q // 2``."""
        layers = self.counts_norm_layers
        if not layers:
            return 0
        return max(layer.q.gain_shift for layer in layers) + self.num.rsqrt_frac_bits + 2

    @property
    def weight_rows(self) -> int:
        return sum(layer.tiles * layer.n_in for layer in self.layers)

    @property
    def const_rows(self) -> int:
        return sum(layer.tiles for layer in self.layers)

    @property
    def weight_bits_total(self) -> int:
        """Bits of weight memory, padding of the last tile included."""
        return self.weight_rows * self.array.columns * self.num.weight_bits

    @property
    def external_weights(self) -> bool:
        """Whether the weights exceed ``array.weight_budget_kbit`` and are read through the
        external-memory port."""
        budget = self.array.weight_budget_kbit
        return budget is not None and self.weight_bits_total > budget * 1024

    @property
    def weight_store(self) -> str:
        """Where the weights live, as reports name it: ``"external"`` or ``"on-chip"``."""
        return "external" if self.external_weights else "on-chip"

    @property
    def row_bits(self) -> int:
        """Bits of one weight row (``columns`` weights)."""
        return self.array.columns * self.num.weight_bits

    @property
    def beats_per_row(self) -> int:
        """External-port beats per weight row."""
        return -(-self.row_bits // self.array.external_bus_bits)

    @property
    def weight_addr_bits(self) -> int:
        return max(1, ceil_log2(self.weight_rows))
