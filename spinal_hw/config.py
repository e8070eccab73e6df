"""The one parameter object.

A :class:`Config` is loaded from YAML, validated on construction and frozen. The torch model,
the quantiser, the golden model and (later) the generator, cycle model and reports all read
this object; no parameter is written twice anywhere in the project.

Network dimensions normally come from a checkpoint. A config may state them; a checkpoint
that contradicts a stated dimension is an error (see :meth:`NetworkConfig.reconcile`).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
import stat
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError, one_line
from .paths import config_path

__all__ = ["ArrayConfig", "Config", "NetworkConfig", "NumericsConfig", "PolicyConfig",
           "RuntimeConfig", "TrainConfig", "file_kind", "load_config", "not_seekable",
           "read_capped", "read_config"]


def _check_int(where: str, value: Any, lo: int, hi: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where} must be an integer, not {value!r}")
    if value < lo or (hi is not None and value > hi):
        span = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ConfigError(f"{where} must be {span}, not {value}")


def _check_bool(where: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ConfigError(f"{where} must be true or false, not {value!r}")


@dataclass(frozen=True)
class NetworkConfig:
    """Topology of the spinal SNN (REFERENCE section 2).

    ``None`` dimensions are taken from the checkpoint. The flags cannot be read from a
    state_dict (they have no tensors), so they always come from here.

    Attributes
    ----------
    d_in : int or None
        Latent width (768 upstream).
    hidden : int or None
        Width of the input LIF layer and of every hidden block (1536 upstream).
    blocks : int or None
        Number of hidden LIF blocks (2 upstream).
    integrator : int or None
        Width of the leaky-integrator layer ``li_out`` (1536 upstream).
    d_out : int or None
        Action dimension (7 upstream).
    timesteps : int
        Tokens per inference, used as time steps (4 on LIBERO).
    residual : bool
        Spiking-ResNet form ``x + LIF(Linear(LN(x)))`` for the hidden blocks (paper text);
        upstream code has no residual add.
    layer_norm : bool or None
        LayerNorm before every Linear (upstream). Off: plain Linear layers. ``None``: read
        from the checkpoint (on when building a fresh model).
    persistent_state : bool
        Keep membranes across calls (paper text) instead of zeroing them per inference
        (upstream code).
    ln_eps : float
        LayerNorm epsilon.
    """

    d_in: int | None = None
    hidden: int | None = None
    blocks: int | None = None
    integrator: int | None = None
    d_out: int | None = None
    timesteps: int = 4
    residual: bool = False
    layer_norm: bool | None = None
    persistent_state: bool = False
    ln_eps: float = 1e-5

    def __post_init__(self) -> None:
        for name in ("d_in", "hidden", "integrator", "d_out"):
            value = getattr(self, name)
            if value is not None:
                _check_int(f"network.{name}", value, 1)
        if self.blocks is not None:
            _check_int("network.blocks", self.blocks, 0)
        _check_int("network.timesteps", self.timesteps, 1, 64)
        for name in ("residual", "persistent_state"):
            _check_bool(f"network.{name}", getattr(self, name))
        if self.layer_norm is not None:
            _check_bool("network.layer_norm", self.layer_norm)
        if not isinstance(self.ln_eps, (int, float)) or not (0 < self.ln_eps < 1):
            raise ConfigError(f"network.ln_eps must be a number in (0, 1), not {self.ln_eps!r}")

    @property
    def complete(self) -> bool:
        """True when every dimension is known (no checkpoint needed to build a model)."""
        return None not in (self.d_in, self.hidden, self.blocks, self.integrator, self.d_out)

    def reconcile(self, dims: dict[str, int], source: str) -> NetworkConfig:
        """Fill unknown dimensions from ``dims`` (read from ``source``); reject contradictions."""
        for name, value in dims.items():
            stated = getattr(self, name)
            if stated is not None and stated != value:
                raise ConfigError(
                    f"network.{name} is {stated} in the config but {value} in {source}"
                )
        return dataclasses.replace(self, **dims)


@dataclass(frozen=True)
class NumericsConfig:
    """Fixed-point formats of the integer datapath (``docs/numerics.md``).

    Attributes
    ----------
    input_bits : int
        Signed width of a quantised (normalised) latent element.
    weight_bits : int
        Signed width of every synaptic weight (per-row symmetric scale).
    membrane_bits : int
        Signed width of every membrane, threshold, bias and integrator register.
    beta_frac_bits : int
        Fractional bits of the unsigned decay factor; ``beta = 1.0`` is representable.
    gain_bits : int
        Unsigned width of the LayerNorm gain ``G`` (1 / (N sigma)) table entries.
    rsqrt_frac_bits : int
        Fractional bits of the integer square root inside the gain function.
    input_clip_percentile : float
        Calibration percentile of ``|x_hat|`` that maps to full scale of the input format.
    membrane_headroom_bits : int
        Bits kept free above the largest calibrated membrane, threshold or bias magnitude.
    calib_sequences : int
        Synthetic calibration sequences drawn when no ``--calib`` latents are given.
    calib_seed : int
        Seed of those synthetic sequences.
    """

    input_bits: int = 8
    weight_bits: int = 8
    membrane_bits: int = 24
    beta_frac_bits: int = 12
    gain_bits: int = 16
    rsqrt_frac_bits: int = 8
    input_clip_percentile: float = 99.99
    membrane_headroom_bits: int = 2
    calib_sequences: int = 256
    calib_seed: int = 0

    def __post_init__(self) -> None:
        _check_int("numerics.input_bits", self.input_bits, 2, 16)
        _check_int("numerics.weight_bits", self.weight_bits, 2, 16)
        _check_int("numerics.membrane_bits", self.membrane_bits, 8, 40)
        _check_int("numerics.beta_frac_bits", self.beta_frac_bits, 1, 24)
        _check_int("numerics.gain_bits", self.gain_bits, 4, 24)
        _check_int("numerics.rsqrt_frac_bits", self.rsqrt_frac_bits, 0, 16)
        _check_int("numerics.membrane_headroom_bits", self.membrane_headroom_bits, 0, 8)
        _check_int("numerics.calib_sequences", self.calib_sequences, 1)
        _check_int("numerics.calib_seed", self.calib_seed, 0)
        p = self.input_clip_percentile
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (50 <= p <= 100):
            raise ConfigError(
                f"numerics.input_clip_percentile must be a number in [50, 100], not {p!r}"
            )
        if self.membrane_bits + self.beta_frac_bits + 1 > 53:
            raise ConfigError(
                f"numerics.membrane_bits + numerics.beta_frac_bits must be at most 52 (the "
                f"leak product beta * mem stays exact), not "
                f"{self.membrane_bits + self.beta_frac_bits}")
        if self.membrane_headroom_bits >= self.membrane_bits - 4:
            raise ConfigError(
                f"numerics.membrane_headroom_bits must be below membrane_bits - 4 "
                f"({self.membrane_bits - 4}), not {self.membrane_headroom_bits}"
            )


#: Values of ``array.dataflow``.
DATAFLOWS = ("broadcast", "row_parallel")
#: What a PE does with its operand (``array.pe``): multiply it in one cycle, or add the
#: weight once per set bit of it, one bit-plane per cycle.
PE_KINDS = ("multiply", "bit_serial")
#: Where ``spinal-hw size`` may put the weights: on chip, through the external port, or on
#: chip unless they exceed the device's block RAM.
WEIGHT_PLACEMENTS = ("auto", "on-chip", "external")
#: Columns per neuron unit (``array.neuron_share``) ``spinal-hw size`` tries by default.
NEURON_SHARES = (1, 2, 4, 8)


@dataclass(frozen=True)
class ArrayConfig:
    """Shape and clock of the accelerator (``docs/architecture.md``).

    The array has ``network.timesteps`` rows (one per time step of the window: one weight
    read serves every row) and ``columns`` columns (one neuron each: one input spike serves
    every column). Layers wider than ``columns`` are tiled over the columns.

    Attributes
    ----------
    columns : int
        Neuron columns of the PE array.
    clock_mhz : float
        Clock the latency figures are quoted at (the paper's processor runs at 20 MHz), 1 kHz
        to 1 GHz.
    dataflow : {"broadcast", "row_parallel"}
        How the rows of a spiking layer get their inputs. ``broadcast`` (the paper's):
        one list of inputs active anywhere in the window, one weight row read per input
        serving every row; a row idles where its input did not spike. ``row_parallel``:
        each row walks its own list of the inputs that spiked at its time step and reads
        its own weight row (one weight-memory read port per row), so every issued
        accumulate is useful. The input layer (dense words) is broadcast in both.
    weight_budget_kbit : float or None
        On-chip weight memory available (1 kbit = 1024 bits); ``None``: unlimited. Weights
        beyond it are read through the external-memory port instead (broadcast only).
    external_bus_bits : int
        Width of the external weight port's data beats: a weight row of ``columns x
        weight_bits`` bits takes ``ceil(row / bus)`` beats, one per cycle.
    external_latency : int
        Cycles from a row request to its first beat (the memory system's latency).
    neuron_share : int
        Columns that share one neuron unit (it must divide ``columns``). A unit updates
        its columns one after the other, ``T`` steps each, so a tile's ``NEU`` phase takes
        ``neuron_share x T`` cycles instead of ``T``, for ``1 / neuron_share`` of the
        units' logic: the units idle during every ``ACC`` phase otherwise.
    pe : {"multiply", "bit_serial"}
        ``multiply`` (the paper's): every PE multiplies its weight by its operand (an input
        word, a spike or a residual count) in one cycle, a DSP block or a LUT multiplier
        each. ``bit_serial``: every PE only adds; a multi-bit operand takes one cycle per
        bit (``input_bits`` for the input layer, whose top bit subtracts, ``count_bits`` for
        residual counts), its weight shifted once per column in the feed, while a spike
        takes one cycle as before. No PE needs a multiplier; the layers of multi-bit
        operands accumulate that many times longer.
    """

    columns: int = 16
    clock_mhz: float = 20.0
    dataflow: str = "broadcast"
    weight_budget_kbit: float | None = None
    external_bus_bits: int = 64
    external_latency: int = 8
    neuron_share: int = 1
    pe: str = "multiply"

    def __post_init__(self) -> None:
        _check_int("array.columns", self.columns, 1, 4096)
        if self.dataflow not in DATAFLOWS:
            raise ConfigError(f"array.dataflow must be one of {', '.join(DATAFLOWS)}, not "
                              f"{self.dataflow!r}")
        if self.pe not in PE_KINDS:
            raise ConfigError(f"array.pe must be one of {', '.join(PE_KINDS)}, not "
                              f"{self.pe!r}")
        b = self.weight_budget_kbit
        # Not infinity: null says unlimited, and inf would be written to the artifact's
        # manifest and the summaries as Infinity, which is not JSON.
        if b is not None and (isinstance(b, bool) or not isinstance(b, (int, float))
                              or not 0 <= b < math.inf):
            raise ConfigError(f"array.weight_budget_kbit must be a finite number >= 0 or null "
                              f"(unlimited), not {b!r}")
        _check_int("array.external_bus_bits", self.external_bus_bits, 1, 4096)
        _check_int("array.external_latency", self.external_latency, 2, 1024)
        _check_int("array.neuron_share", self.neuron_share, 1, 4096)
        if self.columns % self.neuron_share:
            raise ConfigError(f"array.neuron_share must divide array.columns "
                              f"({self.columns}), not {self.neuron_share}")
        c = self.clock_mhz
        # The shell's CLOCK_KHZ register (and the topology hash) hold the clock in whole kHz:
        # below 1 kHz it would read 0, a clock the driver could not rebuild the array from.
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not (0.001 <= c <= 1000):
            raise ConfigError(f"array.clock_mhz must be a number in [0.001, 1000] (the AXI "
                              f"shell's CLOCK_KHZ register counts whole kHz), not {c!r}")


@dataclass(frozen=True)
class PolicyConfig:
    """The host tiers around the spinal network: cortex, Q-Former, cerebellum.

    The spinal network's own sizes (``network``) fix the Q-Former's output: ``timesteps``
    queries of width ``d_in``. Upstream sizes (REFERENCE section 2) in brackets.

    Attributes
    ----------
    cortex_hidden, cortex_layers, cortex_heads : int
        Built-in vision-language encoder (:class:`~neurovla_host.cortex.TinyVLEncoder`):
        token width, transformer layers, attention heads [Qwen2.5-VL-3B: 2048, 36, 16].
    image_size, patch_size : int
        Images are resized to ``image_size`` squared and cut into ``patch_size`` patches
        [224, 14].
    max_text_tokens : int
        Instruction bytes kept.
    qformer_layers : str
        Hidden states the Q-Former reads, python-slice style ["36:37"].
    qformer_heads : int
        Attention heads of each cross-attention block [8].
    state_dim : int
        Robot-state width the cerebellum reads [8]; the dataset mapping must give as many.
    history : int
        State-history length [16].
    gru_hidden, gru_layers, fuse, head : int
        Cerebellum widths [64, 2, 256, 256].
    passes : int
        Refinement passes per control step [2].
    seed : int
        Initialisation seed of the host tiers.
    """

    cortex_hidden: int = 64
    cortex_layers: int = 2
    cortex_heads: int = 4
    image_size: int = 64
    patch_size: int = 16
    max_text_tokens: int = 64
    qformer_layers: str = "-1:"
    qformer_heads: int = 4
    state_dim: int = 14
    history: int = 16
    gru_hidden: int = 64
    gru_layers: int = 2
    fuse: int = 64
    head: int = 64
    passes: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("cortex_hidden", "cortex_layers", "cortex_heads", "image_size",
                     "patch_size", "max_text_tokens", "qformer_heads", "state_dim", "history",
                     "gru_hidden", "gru_layers", "fuse", "head", "passes"):
            _check_int(f"policy.{name}", getattr(self, name), 1)
        _check_int("policy.seed", self.seed, 0)
        if self.cortex_hidden % self.cortex_heads:
            raise ConfigError(f"policy.cortex_hidden must be a multiple of policy.cortex_heads "
                              f"({self.cortex_heads}), not {self.cortex_hidden}")
        if self.image_size % self.patch_size:
            raise ConfigError(f"policy.image_size must be a multiple of policy.patch_size "
                              f"({self.patch_size}), not {self.image_size}")
        if not isinstance(self.qformer_layers, str):
            raise ConfigError(f"policy.qformer_layers must be a slice string such as '-1:', "
                              f"not {self.qformer_layers!r}")


@dataclass(frozen=True)
class RuntimeConfig:
    """The multi-rate control loop (:mod:`neurovla_host.runtime`).

    Attributes
    ----------
    cortex_every : int
        Control steps per cortex call; the cerebellum and the spinal network run every step.
    queue_depth : int
        Latent requests the accelerator queue holds before the host blocks.
    control_hz : float or None
        Control rate; ``None`` takes the dataset's fps. Its period is the budget the
        accelerator's latency is checked against.
    torch_threads : int
        Intra-op threads torch may use in the loop. One by default: the host tiers run
        batch-1 steps of small layers, where a second thread only adds synchronisation
        (measured here: 5.4 ms per refinement on one thread, 0.5 s on two when the other
        core is busy with the simulator).
    """

    cortex_every: int = 10
    queue_depth: int = 4
    control_hz: float | None = None
    torch_threads: int = 1

    def __post_init__(self) -> None:
        _check_int("runtime.cortex_every", self.cortex_every, 1)
        _check_int("runtime.queue_depth", self.queue_depth, 1, 1024)
        _check_int("runtime.torch_threads", self.torch_threads, 1, 256)
        c = self.control_hz
        if c is not None and (isinstance(c, bool) or not isinstance(c, (int, float))
                              or not 0 < c <= 100_000):
            raise ConfigError(f"runtime.control_hz must be a number in (0, 100000] or null, "
                              f"not {c!r}")


@dataclass(frozen=True)
class TrainConfig:
    """Behaviour cloning of the policy (``spinal-hw train``, :mod:`neurovla_host.train`).

    Attributes
    ----------
    steps : int
        Optimiser steps (``--steps`` overrides).
    batch_size : int
        Recorded chunks per step.
    lr : float
        AdamW learning rate, constant after the warm-up (so that a run resumed with more
        steps follows the same schedule as one started with them).
    warmup_steps : int
        Linear warm-up of the learning rate from ``lr / warmup_steps``.
    weight_decay : float
        AdamW decoupled weight decay.
    grad_clip : float
        Largest global gradient norm; 0 disables clipping.
    holdout_episodes : int
        The dataset's last episodes kept out of training for the offline action error.
    checkpoint_every : int
        Steps between checkpoints (one is always written at the end).
    threads : int
        Intra-op threads torch may use. One by default: the layers are small, and on this
        2-core machine a second thread made a step 6x slower whenever the other core was
        busy (measured). A result is reproduced bit for bit only with the same count.
    qat : bool
        Quantisation-aware training of the spinal SNN (``--qat``; :mod:`quantize.fakequant`).
    seed : int
        Seed of the batch order (``--seed`` overrides it and ``policy.seed``).
    """

    steps: int = 2000
    batch_size: int = 64
    lr: float = 1e-3
    warmup_steps: int = 50
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    holdout_episodes: int = 2
    checkpoint_every: int = 250
    threads: int = 1
    qat: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        _check_int("train.steps", self.steps, 1)
        _check_int("train.batch_size", self.batch_size, 1, 65536)
        _check_int("train.warmup_steps", self.warmup_steps, 0)
        _check_int("train.holdout_episodes", self.holdout_episodes, 0)
        _check_int("train.checkpoint_every", self.checkpoint_every, 1)
        _check_int("train.threads", self.threads, 1, 256)
        _check_int("train.seed", self.seed, 0)
        _check_bool("train.qat", self.qat)
        for name, lo, hi in (("lr", 0.0, 1.0), ("weight_decay", 0.0, 1.0),
                             ("grad_clip", 0.0, 1e6)):
            v = getattr(self, name)
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi
                    or (name == "lr" and v == 0)):
                span = "(0, 1]" if name == "lr" else f"[{lo:g}, {hi:g}]"
                raise ConfigError(f"train.{name} must be a number in {span}, not {v!r}")


@dataclass(frozen=True)
class Config:
    """Everything one design point is made of; see the module docstring."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    numerics: NumericsConfig = field(default_factory=NumericsConfig)
    array: ArrayConfig = field(default_factory=ArrayConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, the inverse of :func:`config_from_dict`."""
        return dataclasses.asdict(self)

    def with_network(self, network: NetworkConfig) -> Config:
        return dataclasses.replace(self, network=network)


_SECTIONS = {"network": NetworkConfig, "numerics": NumericsConfig, "array": ArrayConfig,
             "policy": PolicyConfig, "runtime": RuntimeConfig, "train": TrainConfig}


def _shown(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters: a file that is not a config (``--config
    /etc/passwd``) parses as one long string, which the refusal quoted whole."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def config_from_dict(data: Any, source: str) -> Config:
    """Build a :class:`Config` from parsed YAML, naming ``source`` in every error."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping of sections, not "
                          f"{_shown(data)}")
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise ConfigError(
            f"{source}: unknown section {unknown[0]!r} (expected one of {sorted(_SECTIONS)})"
        )
    parts = {}
    for name, cls in _SECTIONS.items():
        # Only an absent or empty (null) section means "defaults": ``network: 0`` or
        # ``network: []`` is a mistake, not a request for the defaults.
        section = data.get(name)
        if section is None:
            section = {}
        if not isinstance(section, dict):
            raise ConfigError(f"{source}: section {name!r} must be a mapping of fields, not "
                              f"{_shown(section)}")
        allowed = {f.name for f in fields(cls)}
        extra = sorted(set(section) - allowed)
        if extra:
            raise ConfigError(
                f"{source}: unknown field '{name}.{extra[0]}' (expected one of {sorted(allowed)})"
            )
        try:
            parts[name] = cls(**section)
        except ConfigError as err:
            raise ConfigError(f"{source}: {err}") from None
    return Config(**parts)


class _DuplicateKey(yaml.YAMLError):
    """A mapping that gives one key twice (PyYAML would silently keep the last value)."""

    def __init__(self, key: Any, line: int, first: int):
        super().__init__(f"duplicate key {key!r} at line {line} (first given at line {first})")


#: The most bytes a YAML input (config, mapping, device table) is read to: the shipped ones are
#: under 5 KB, and read_bytes of /dev/zero or of a multi-gigabyte file given by mistake
#: filled the memory until the OOM killer ended the process.
MAX_YAML_BYTES = 1 << 20
#: The most values a YAML document may hold with its aliases expanded: nine nested lists of
#: ten aliases each (some 300 bytes) are 10**9 values, which the repr in an error message, or
#: any walk over them, builds in full (6 levels took 1 GB).
MAX_YAML_VALUES = 10_000


class _Expansive(yaml.YAMLError):
    """A document whose aliases expand past :data:`MAX_YAML_VALUES` values, or into itself."""


def _expanded_values(root: yaml.Node) -> int:
    """The values ``root`` holds with every alias expanded (each node counted once per place
    it appears), counted from the shared nodes the composer built, never expanded."""
    sizes: dict[int, int] = {}
    open_: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if key in sizes:
            continue
        children = ([item for pair in node.value for item in pair]
                    if isinstance(node, yaml.MappingNode)
                    else node.value if isinstance(node, yaml.SequenceNode) else [])
        if not children_done:
            if key in open_:
                raise _Expansive("refers to itself (an alias inside its own anchor)")
            open_.add(key)
            stack.append((node, True))
            stack.extend((child, False) for child in children if id(child) not in sizes)
            continue
        open_.discard(key)
        sizes[key] = min(1 + sum(sizes[id(child)] for child in children), MAX_YAML_VALUES + 1)
    return sizes[id(root)]


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping, and a document whose
    aliases expand past :data:`MAX_YAML_VALUES` values."""

    def compose_document(self) -> yaml.Node:
        node = super().compose_document()
        if node is not None and _expanded_values(node) > MAX_YAML_VALUES:
            raise _Expansive(f"holds more than {MAX_YAML_VALUES} values with its aliases "
                             "expanded")
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # "<<" merges may be overridden by explicit keys; that is by design
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:
                continue  # unhashable key: the base class reports it
            line = key_node.start_mark.line + 1
            if first is not None:
                raise _DuplicateKey(key, line, first)
            seen[key] = line
        return super().construct_mapping(node, deep)


#: What a path that is no regular file is, by the first test of its mode that holds.
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a pipe (FIFO)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def file_kind(path: str | Path) -> str | None:
    """What ``path`` is when it is there and is no regular file (``"a pipe (FIFO)"``, ``"a
    directory"``, ...), links followed; ``None`` for a regular file or nothing there (the
    reader then names the problem as it always has)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISREG(mode):
        return None
    return next((kind for test, kind in _KINDS if test(mode)), "no regular file")


def not_seekable(path: str | Path, what: str) -> str | None:
    """The one-line refusal of ``path`` when it is a FIFO, device or socket, which ``what``
    (a binary input such as ``"a checkpoint"``) cannot be, since its reader seeks in it: a
    FIFO that nothing writes is waited on forever in ``open()``. ``None`` for a regular
    file, a directory or nothing there, which the reader refuses in its own words."""
    kind = file_kind(path)
    if kind is None or kind == "a directory":
        return None
    return (f"{path}: {kind}, expected a regular file ({what} is read by seeking in it, not "
            "as a stream)")


#: How long a FIFO that nothing writes to is waited on for a writer before it is refused: a
#: writer blocked in its own open() of a named FIFO is let in only by the reader's open, and
#: has this long to get there on a loaded machine (a millisecond when idle).
FIFO_WRITER_WAIT_S = 2.0
#: The most bytes one read of a FIFO asks for (a pipe gives at most 64 KiB a read; a larger
#: request only allocates a larger buffer each time).
_FIFO_READ = 1 << 20


class NoWriter(OSError):
    """A FIFO with nothing in it and no process that has it open for writing (its
    ``strerror`` says so, and what was expected)."""

    def __init__(self, waited: float):
        super().__init__(None, f"a pipe that nothing was written to in {waited:g} s and no "
                               f"process has open for writing; expected a file, or a pipe a "
                               f"process writes, as <(...) gives")


def read_capped(path: str | Path, limit: int) -> bytes:
    """The first ``limit + 1`` bytes of ``path`` (more than ``limit`` says it is too large).

    A FIFO is read as its writer writes it (``--config <(...)``, bash's process
    substitution, is such a pipe), but one that no process writes would block the plain
    ``open`` forever: it is opened without blocking, and when it stays empty with no writer
    for :data:`FIFO_WRITER_WAIT_S` it is refused (:class:`NoWriter`). A pipe whose writer
    holds it open is waited on as long as the writer takes, as ``cat`` waits.

    Raises
    ------
    OSError
        As ``open`` and ``read`` raise it, or :class:`NoWriter`; its ``strerror`` says why.
    """
    try:
        fifo = stat.S_ISFIFO(os.stat(path).st_mode)
    except OSError:
        fifo = False  # open() below names the problem
    if not fifo:
        with open(path, "rb") as f:
            return f.read(limit + 1)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        chunks = [_first_fifo_bytes(fd, min(limit + 1, _FIFO_READ))]
        # Blocking from here: a writer is (or was) there, and the rest comes as it writes.
        os.set_blocking(fd, True)
        got = len(chunks[0])
        while got <= limit:
            chunk = os.read(fd, min(limit + 1 - got, _FIFO_READ))
            if not chunk:
                break
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def _first_fifo_bytes(fd: int, size: int) -> bytes:
    """The first bytes of the non-blocking FIFO ``fd``, or ``b""`` when a writer holds it
    open with nothing written yet; :class:`NoWriter` when it stays empty without one."""
    deadline = time.monotonic() + FIFO_WRITER_WAIT_S
    while True:
        try:
            chunk = os.read(fd, size)
        except BlockingIOError:
            return b""  # empty, but a writer has it open: the blocking read waits for it
        if chunk:
            return chunk
        # End of file: no writer now, either none yet (one blocked in its open() of a named
        # FIFO comes in a moment) or one that closed it without writing a byte.
        if time.monotonic() >= deadline:
            raise NoWriter(FIFO_WRITER_WAIT_S)
        # Not select(): a writer that came and went leaves the FIFO "readable" at end of
        # file, and select would spin until the deadline.
        time.sleep(0.02)


@functools.lru_cache(maxsize=64)
def _parse_yaml(text: str) -> Any:
    # `spinal-hw size` prices hundreds of design points, each reading the same energy
    # coefficients: PyYAML took a fifth of its time. Keyed by the text, so an edited file
    # is parsed again; a failed parse raises and is not cached.
    return yaml.load(text, Loader=_StrictLoader)


def read_yaml(path: str | Path, what: str) -> Any:
    """Parse a YAML file; an unreadable file, a file that is not UTF-8 text, bad YAML or a key
    given twice in one mapping is a one-line :class:`ConfigError` naming the file (and the
    line) and ``what`` it should have been. A pipe is read as it is written (a FIFO without
    a writer is refused, :func:`read_capped`)."""
    path = Path(path)
    try:
        raw = read_capped(path, MAX_YAML_BYTES)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {what} ({err.strerror})") from None
    if len(raw) > MAX_YAML_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_YAML_BYTES >> 20} MiB, not a {what} (a "
                          "YAML file)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: {what} is not UTF-8 text (byte 0x{raw[err.start]:02x} at "
                          f"offset {err.start})") from None
    try:
        # A copy: the parse is shared by every read of the same text, callers may edit theirs.
        return copy.deepcopy(_parse_yaml(text))
    except _DuplicateKey as err:
        raise ConfigError(f"{path}: {what} has a {err}") from None
    except _Expansive as err:
        raise ConfigError(f"{path}: {what} {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None
    except ValueError as err:
        # A scalar the safe loader cannot build: a date such as 2001-13-45, an integer of
        # more digits than Python converts. (Its hint about sys.set_int_max_str_digits is
        # Python's, not the user's.)
        reason = one_line(err).split(";")[0]
        raise ConfigError(f"{path}: not valid YAML ({reason})") from None


def load_config(path: str | Path | None) -> Config:
    """Load and validate a YAML config; ``None`` gives the defaults.

    ``path`` is a file, or the name of a shipped config such as ``compact`` or
    ``neurovla_libero`` (:func:`spinal_hw.paths.config_path`).
    """
    if path is None:
        return Config()
    return read_config(path)[0]


def read_config(path: str | Path) -> tuple[Config, dict[str, Any]]:
    """The config ``path`` names (as :func:`load_config`) and its sections as the file gives
    them (``{}`` for an empty file): what a caller needs that tells a field the file sets
    from a default. The file is read once: a pipe (``--config <(...)``) can be read only
    once."""
    if not str(path):
        # Path("") is ".", and the refusal would name the working directory.
        raise ConfigError("--config: expected a YAML file or a shipped config's name, not ''")
    path = config_path(path)
    given = read_yaml(path, "config")
    return config_from_dict(given, str(path)), given if isinstance(given, dict) else {}


def ceil_log2(n: int) -> int:
    """Bits needed to count ``0 .. n - 1`` (0 for ``n <= 1``)."""
    return 0 if n <= 1 else math.ceil(math.log2(n))
