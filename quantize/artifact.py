"""The quantised artifact: integer parameters of every layer, on disk and in memory.

Layout of an artifact directory (format version 1)::

    manifest.json        format, config, input format, per-layer scalars, sha256 of every file
    arrays/<layer>.<field>.npy    integer arrays (int64), the golden model's inputs
    mem/<layer>.<field>.hex       the same words for ``$readmemh`` (two's complement hex)
    report.json, report.png       the quantisation report

Directories are written atomically: everything goes to a hidden sibling directory that is
renamed into place only when complete, so a failed run leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinal_hw import __version__
from spinal_hw.config import Config, config_from_dict
from spinal_hw.errors import ArtifactError, ConfigError

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "Artifact",
    "LayerQ",
    "atomic_directory",
    "load_artifact",
    "save_artifact",
]

FORMAT = "spinal-hw-artifact"
FORMAT_VERSION = 1

#: The float spinal state_dict the artifact was quantised from (for the float backend).
FLOAT_MODEL = "float/spinal.pt"

#: Per-layer integer arrays and the register width each is stored in (``None``: membrane).
ARRAY_FIELDS = ("weight", "rowsum", "bias", "beta", "threshold", "gain_table", "out_bias")


@dataclass(frozen=True, eq=False)
class LayerQ:
    """Integer parameters of one layer of the datapath (``docs/numerics.md`` section 3).

    Attributes
    ----------
    name : str
        Upstream module name of the neurons (``lif_in``, ``mlp_resnet_blocks.0.ffn.2``,
        ``li_out``).
    kind : {"lif", "integrator"}
        Spiking layer with subtractive reset, or the folded leaky integrator (no reset).
    source : {"input", "spikes", "counts"}
        What the layer reads: multi-bit latents, binary spikes, or residual spike counts.
    norm : bool
        The LayerNorm before the Linear is folded in (``D = N A - S1 R``, gain ``G``).
    weight : ndarray
        ``[n_out, n_in]`` signed ``weight_bits`` words.
    rowsum : ndarray
        ``R_i = sum_j weight[i, j]`` (empty when ``norm`` is off).
    bias, threshold : ndarray
        ``[n_out]`` membrane-format words (threshold empty for the integrator).
    beta : ndarray
        ``[n_out]`` unsigned decays with ``beta_frac_bits`` fractional bits.
    gain_table : ndarray
        ``G`` indexed by spike count ``c = 0..n_in`` (``norm`` and binary ``source`` only).
    out_bias : ndarray
        Readout bias added to the integrator (integrator only).
    scale : ndarray
        ``[n_out]`` real value of one membrane LSB of each neuron (float64).
    gain_shift, prod_shift, eps_int : int
        ``G``'s scale exponent, the right shift of ``D * G``, and the ``E`` under the root.
    acc_bits, d_bits, p_bits : int
        Lossless widths of the accumulator ``A``, the numerator ``D`` and the product ``P``.
    """

    name: str
    kind: str
    source: str
    norm: bool
    weight: np.ndarray
    rowsum: np.ndarray
    bias: np.ndarray
    beta: np.ndarray
    threshold: np.ndarray
    gain_table: np.ndarray
    out_bias: np.ndarray
    scale: np.ndarray
    gain_shift: int
    prod_shift: int
    eps_int: int
    acc_bits: int
    d_bits: int
    p_bits: int

    @property
    def n_in(self) -> int:
        return int(self.weight.shape[1])

    @property
    def n_out(self) -> int:
        return int(self.weight.shape[0])

    @property
    def file_stem(self) -> str:
        return self.name.replace(".", "_")

    def scalars(self) -> dict[str, Any]:
        return {
            "name": self.name, "kind": self.kind, "source": self.source, "norm": self.norm,
            "n_in": self.n_in, "n_out": self.n_out, "gain_shift": self.gain_shift,
            "prod_shift": self.prod_shift, "eps_int": self.eps_int, "acc_bits": self.acc_bits,
            "d_bits": self.d_bits, "p_bits": self.p_bits,
        }


@dataclass(frozen=True, eq=False)
class Artifact:
    """A quantised spinal network: config, input format and integer layers.

    ``input_scale`` is the real value of one LSB of the quantised, normalised latent.
    ``layers`` are in network order; the last one is the integrator.
    """

    config: Config
    input_scale: float
    layers: tuple[LayerQ, ...]
    provenance: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @property
    def spiking_layers(self) -> tuple[LayerQ, ...]:
        return tuple(layer for layer in self.layers if layer.kind == "lif")

    @property
    def integrator(self) -> LayerQ:
        return self.layers[-1]

    def load_float_model(self):
        """The float :class:`~neurovla_host.spinal.SpinalSNN` this artifact came from."""
        from neurovla_host.spinal import SpinalSNN, load_state_dict_file

        if self.path is None:
            raise ArtifactError("this artifact was not loaded from disk: no float model")
        path = self.path / FLOAT_MODEL
        return SpinalSNN.from_state_dict(load_state_dict_file(path), self.config.network,
                                         source=str(path))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _word_bits(artifact: Artifact, fieldname: str, layer: LayerQ) -> int:
    num = artifact.config.numerics
    return {
        "weight": num.weight_bits, "beta": num.beta_frac_bits + 1, "gain_table": num.gain_bits,
        "rowsum": layer.acc_bits,
    }.get(fieldname, num.membrane_bits)


def _hex_lines(values: np.ndarray, bits: int) -> str:
    mask = (1 << bits) - 1
    digits = (bits + 3) // 4
    return "".join(f"{int(v) & mask:0{digits}x}\n" for v in values.reshape(-1))


def atomic_directory(out: Path, fill: Callable[[Path], None]) -> None:
    """Create ``out`` by letting ``fill`` populate a hidden sibling, then renaming it.

    A previous ``out`` is replaced only after ``fill`` succeeded; on any error the partial
    directory is removed and ``out`` is untouched.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        fill(tmp)
        if out.exists():
            out.rename(old)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not out.exists():
            old.rename(out)
        raise
    shutil.rmtree(old, ignore_errors=True)


def save_artifact(artifact: Artifact, out: Path,
                  extra_files: Callable[[Path], None] | None = None) -> None:
    """Write ``artifact`` to ``out`` atomically; ``extra_files`` adds files (the report)."""

    def fill(root: Path) -> None:
        (root / "arrays").mkdir()
        (root / "mem").mkdir()
        layers = []
        for layer in artifact.layers:
            entry = layer.scalars()
            entry["arrays"] = {}
            entry["mem"] = {}
            for name in (*ARRAY_FIELDS, "scale"):
                values = getattr(layer, name)
                if values.size == 0:
                    continue
                rel = f"arrays/{layer.file_stem}.{name}.npy"
                np.save(root / rel, values)
                entry["arrays"][name] = rel
                if name == "scale":
                    continue
                # Weights are stored input-major (address = j * n_out + i): the array fetches
                # every column's weight of one active input j per memory row.
                words = values.T if name == "weight" else values
                mrel = f"mem/{layer.file_stem}.{name}.hex"
                (root / mrel).write_text(_hex_lines(words, _word_bits(artifact, name, layer)))
                entry["mem"][name] = {"file": mrel, "width": _word_bits(artifact, name, layer),
                                      "depth": int(values.size)}
            layers.append(entry)
        if extra_files is not None:
            extra_files(root)
        files = {
            str(p.relative_to(root)): _sha256(p)
            for p in sorted(root.rglob("*")) if p.is_file()
        }
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "tool_version": __version__,
            "config": artifact.config.to_dict(),
            "input": {"scale": artifact.input_scale,
                      "bits": artifact.config.numerics.input_bits,
                      "layer_norm": bool(artifact.config.network.layer_norm),
                      "ln_eps": artifact.config.network.ln_eps},
            "layers": layers,
            "provenance": artifact.provenance,
            "files": files,
        }
        (root / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=False)
                                            + "\n")

    atomic_directory(Path(out), fill)


def load_artifact(path: str | Path) -> Artifact:
    """Read and verify an artifact directory (format, sha256 of every file, shapes)."""
    root = Path(path)
    mpath = root / "manifest.json"
    try:
        manifest = json.loads(mpath.read_text())
    except FileNotFoundError:
        raise ArtifactError(f"{mpath}: no manifest (not a spinal-hw artifact directory)") from None
    except (OSError, json.JSONDecodeError) as err:
        raise ArtifactError(f"{mpath}: unreadable manifest ({err})") from None
    if manifest.get("format") != FORMAT:
        raise ArtifactError(f"{mpath}: field 'format' is {manifest.get('format')!r}, "
                            f"expected {FORMAT!r}")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(f"{mpath}: field 'format_version' is "
                            f"{manifest.get('format_version')!r}, expected {FORMAT_VERSION}")
    for rel, digest in manifest["files"].items():
        fpath = root / rel
        if not fpath.is_file():
            raise ArtifactError(f"{fpath}: listed in the manifest but missing")
        if _sha256(fpath) != digest:
            raise ArtifactError(f"{fpath}: sha256 differs from the manifest (file changed)")
    try:
        config = config_from_dict(manifest["config"], f"{mpath} field 'config'")
    except ConfigError as err:
        raise ArtifactError(str(err)) from None
    layers = []
    for entry in manifest["layers"]:
        arrays = {}
        for name in (*ARRAY_FIELDS, "scale"):
            rel = entry["arrays"].get(name)
            dtype = np.float64 if name == "scale" else np.int64
            arrays[name] = (np.load(root / rel, allow_pickle=False) if rel
                            else np.zeros(0, dtype=dtype))
        layer = LayerQ(**{k: entry[k] for k in ("name", "kind", "source", "norm", "gain_shift",
                                                 "prod_shift", "eps_int", "acc_bits", "d_bits",
                                                 "p_bits")}, **arrays)
        if (layer.n_in, layer.n_out) != (entry["n_in"], entry["n_out"]):
            raise ArtifactError(f"{root / entry['arrays']['weight']}: shape "
                                f"{list(layer.weight.shape)} contradicts the manifest")
        layers.append(layer)
    return Artifact(config=config, input_scale=float(manifest["input"]["scale"]),
                    layers=tuple(layers), provenance=manifest.get("provenance", {}), path=root)
