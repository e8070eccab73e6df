"""Loadable weights of the AXI shell (issue 15): new numbers for a generated design, without
new Verilog.

The shell's Verilog loads its on-chip memories (weights, per-neuron constants, gain tables)
with ``$readmemh({MEM_DIR, "<name>.hex"})`` (:func:`spinal_hw.generate.loadable_memories`)
and can rewrite them at run time through the register map's ``MEM_*`` window
(:meth:`spinal_hw.shell.driver.SpinalDriver.load_weights`). Both only make sense for an
artifact of the same *topology*: everything the Verilog depends on except the memories'
contents (the configuration, each layer's shape, shifts and bit widths, the memories'
shapes). :func:`topology_hash` is that, as a SHA-256; the generator writes it into the
design's JSON (``shell.topology_hash``) and its first 128 bits into the ``TOPOLOGY_*``
registers, so a host can tell before it loads anything whether the numbers fit the device.

- :func:`images` -- an artifact's ``mem/*.hex`` texts for a design (memory name -> rows);
- :func:`swap_images` -- replace the ``mem/*.hex`` of a generated directory by another
  artifact's (checked, atomic per file): the same Verilog then computes the new network.

Pure Python: no Amaranth, so a board's host can use it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import threading
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from quantize.artifact import Artifact

from .. import memimage
from ..config import ArrayConfig
from ..errors import InputError, OutputError, SpinalError, one_line
from ..fsutil import remove_stale, tmp_sibling
from ..params import HardwareParams
from ..paths import design_description

__all__ = ["TOPOLOGY_WORDS", "design_info", "device_hardware", "hardware_for", "images",
           "shell_params", "swap_images", "topology_hash"]

#: Words of the topology hash in the ``TOPOLOGY_*`` registers (its first 128 bits).
TOPOLOGY_WORDS = 4


def topology_hash(hw: HardwareParams) -> str:
    """SHA-256 (hex) of what the shell's Verilog depends on apart from the memories'
    contents: two artifacts with the same hash run on the same Verilog (only the ``HASH_*``
    constants, the content hash, differ), so one's images can replace the other's."""
    num, arr = hw.artifact.config.numerics, hw.array
    spec: dict[str, Any] = {
        "network": hw.artifact.config.network.__dict__, "numerics": num.__dict__,
        # The array's fields that shape the Verilog (not the weight budget, once on chip).
        "array": {"columns": arr.columns, "clock_khz": round(arr.clock_mhz * 1000),
                  "dataflow": arr.dataflow, "neuron_share": arr.neuron_share,
                  "external": hw.external_weights,
                  **({"bus_bits": arr.external_bus_bits, "latency": arr.external_latency}
                     if hw.external_weights else {}),
                  **({"pe": arr.pe} if hw.bit_serial else {})},
        "rows": hw.rows,
        "widths": {name: getattr(hw, name) for name in (
            "acc_bits", "d_bits", "p_bits", "count_bits", "index_bits", "gain_root_bits",
            "gain_num_bits", "weight_rows", "const_rows", "beats_per_row",
            "weight_addr_bits")},
        "layers": [{**layer.q.scalars(), "tiles": layer.tiles,
                    "weight_base": layer.weight_base, "const_base": layer.const_base,
                    "gain_base": layer.gain_base, "gain_table": int(layer.q.gain_table.size)}
                   for layer in hw.layers],
        "memories": [[m.name, m.width, m.depth] for m in memimage.memories(hw, rows=False)],
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()


def device_hardware(artifact: Artifact, params: dict[str, int]) -> HardwareParams:
    """``artifact`` on the array of a device whose parameter registers read ``params``
    (``COLUMNS``, ``DATAFLOW``, ``NEURON_SHARE``, ``CLOCK_KHZ``, ``PE`` where the map has it;
    weights on chip): what a driver packs the artifact's images for. Its
    :func:`topology_hash` is the device's when the artifact fits it."""
    from .regmap import DATAFLOW_CODES, PE_CODES

    dataflow = {code: name for name, code in DATAFLOW_CODES.items()}[params["DATAFLOW"]]
    pe = {code: name for name, code in PE_CODES.items()}[params.get("PE", 0)]
    array = replace(artifact.config.array, columns=params["COLUMNS"], dataflow=dataflow,
                    neuron_share=params["NEURON_SHARE"], clock_mhz=params["CLOCK_KHZ"] / 1000,
                    weight_budget_kbit=None, pe=pe)
    return HardwareParams.from_artifact(artifact, array)


def images(hw: HardwareParams) -> dict[str, list[int]]:
    """The on-chip memories' rows of ``hw`` (memory name -> rows, select order)."""
    return {m.name: list(m.rows) for m in memimage.memories(hw)}


def shell_params(hw: HardwareParams) -> dict[str, Any]:
    """What the generator records in ``<top>.json``'s ``shell`` section for loadable
    weights: the array it was built with (to rebuild another artifact's images for it) and
    the topology hash."""
    return {"array": asdict(hw.array), "topology_hash": topology_hash(hw)}


def _design_json(directory: str | Path) -> tuple[Path, dict[str, Any]]:
    """The ``<top>.json`` of a generated AXI shell directory and its contents, its shell
    section checked to be what :func:`hardware_for` reads."""
    found = design_description(directory)
    if found is None:
        raise InputError(f"{directory}: no generated design (<top>.json naming its top)")
    candidate, info = found
    shell = info.get("shell")
    if not isinstance(shell, dict) or "topology_hash" not in shell:
        raise InputError(f"{candidate}: not an AXI shell with loadable memories "
                         f"(no shell.topology_hash; generate it with --shell axi)")
    if not (isinstance(shell["topology_hash"], str) and isinstance(shell.get("array"), dict)):
        raise InputError(f"{candidate}: shell.topology_hash and shell.array are not "
                         f"a hash and a mapping (regenerate the design)")
    return candidate, info


def design_info(directory: str | Path) -> dict[str, Any]:
    """The ``<top>.json`` of a generated AXI shell directory.

    Raises
    ------
    InputError
        No such design there, or one generated without loadable memories (or whose shell
        section is damaged).
    """
    return _design_json(directory)[1]


def hardware_for(artifact: Artifact, info: dict[str, Any],
                 source: str | Path = "the design's description") -> HardwareParams:
    """``artifact`` on the array the design of ``info`` (read from ``source``) was generated
    with, checked to have its topology.

    Raises
    ------
    InputError
        The artifact's topology is not the design's (naming the first difference found in
        the configuration, or the layers), or ``info`` is not a generated design's.
    """
    try:
        array = ArrayConfig(**info["shell"]["array"])
    except TypeError as err:         # a key ArrayConfig does not have, or lacks
        raise InputError(f"{source}: shell.array is not an array configuration "
                         f"({one_line(err)}); regenerate the design") from None
    except SpinalError as err:
        raise InputError(f"{source}: shell.{one_line(err)}") from None
    hw = HardwareParams.from_artifact(artifact, array)
    if topology_hash(hw) != info["shell"]["topology_hash"]:
        try:
            detail = _first_difference(hw, info)
        except (KeyError, TypeError, IndexError, ValueError):
            raise InputError(f"{source}: its parameters or layers are not a generated "
                             f"design's (regenerate the design)") from None
        detail = detail or "the configuration, bit widths or memory shapes"
        raise InputError(f"artifact {artifact.path or '(in memory)'}: its topology is not the "
                         f"design's ({detail} differ; another topology needs new Verilog: "
                         f"spinal-hw generate)")
    return hw


def _first_difference(hw: HardwareParams, design: dict[str, Any]) -> str | None:
    if hw.rows != design["parameters"]["rows"]:
        return "the time steps"
    if len(hw.layers) != len(design["layers"]):
        return "the number of layers"
    for layer, theirs in zip(hw.layers, design["layers"], strict=True):
        for key in ("n_in", "n_out", "kind", "norm", "source", "prod_shift", "gain_shift"):
            if getattr(layer.q, key) != theirs[key]:
                return f"layer {layer.index}'s {key}"
    return None


def swap_images(artifact: Artifact, directory: str | Path) -> list[str]:
    """Replace the ``mem/*.hex`` of the generated AXI shell in ``directory`` by
    ``artifact``'s images: the same Verilog, rebuilt or not, then computes ``artifact``.

    Every check runs before anything is written; each file is replaced atomically. The
    design's JSON and register map still describe the design as generated (their content
    hash is the old images'; :func:`spinal_hw.shell.driver.directory_hash` gives the new).

    Returns
    -------
    list of str
        The files written, relative to ``directory``.

    Raises
    ------
    InputError
        No loadable design in ``directory``, or an artifact of another topology.
    """
    root = Path(directory)
    source, info = _design_json(root)
    hw = hardware_for(artifact, info, source)
    texts = {m.file: memimage.hex_text(m.rows, m.width) for m in memimage.memories(hw)}
    if hw.external_weights:          # the AXI4 master's image, in the external memory
        texts["mem/weights_ext.hex"] = memimage.hex_text(memimage.weight_beats(hw),
                                                         hw.array.external_bus_bits)
    for rel in texts:
        if not (root / rel).is_file():
            raise InputError(f"{root / rel}: missing; the design loads it (regenerate it)")
    _replace_together({root / rel: text for rel, text in texts.items()})
    return sorted(texts)


def _replace_together(texts: dict[Path, str]) -> None:
    """Replace every file of ``texts`` by its text, all or none: the images of one network
    are one output (replaced one by one, a failure or Ctrl-C between two left a design
    computing with two networks' numbers). Every text is written to a hidden sibling and
    synced first; the renames follow with Ctrl-C held until the last is done."""
    staged: list[tuple[Path, Path]] = []
    try:
        for path, text in texts.items():
            remove_stale(path)
            tmp = tmp_sibling(path)
            staged.append((tmp, path))
            try:
                tmp.write_text(text)
                fd = os.open(tmp, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
            except OSError as err:
                raise OutputError(f"{path}: cannot write it ({err.strerror or err}); no "
                                  f"image was replaced") from None
        with _interrupt_held():
            for tmp, path in staged:
                os.replace(tmp, path)
    finally:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def _interrupt_held():
    """Hold SIGINT (Ctrl-C) for the block, then raise KeyboardInterrupt if one came."""
    if threading.current_thread() is not threading.main_thread():
        yield                        # signals only reach the main thread's handlers
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)
    if caught:
        raise KeyboardInterrupt
