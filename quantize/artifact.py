"""The quantised artifact: integer parameters of every layer, on disk and in memory.

Layout of an artifact directory (format version 2)::

    manifest.json        format, config, input format, per-layer scalars, sha256 of every
                         file, and digests of its own content
    arrays/<layer>.<field>.npy    integer arrays (int64), the golden model's inputs
    mem/<layer>.<field>.hex       the same words for ``$readmemh`` (two's complement hex)
    report.json, report.png       the quantisation report

Directories are written atomically (:func:`spinal_hw.fsutil.atomic_directory`): everything
goes to a hidden sibling directory that is renamed into place only when complete, so a failed
run leaves nothing behind; an existing directory that is not an artifact is refused.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from spinal_hw import __version__
from spinal_hw.config import Config, config_from_dict, file_kind
from spinal_hw.errors import ArtifactError, ConfigError, OutputError
from spinal_hw.fsutil import atomic_directory, resolve_path, sha256_file
from spinal_hw.paths import ARTIFACT_FORMAT, ARTIFACT_MANIFEST, is_artifact_dir

from .fixed import signed_range

__all__ = [
    "ARTIFACT_WHAT",
    "FORMAT",
    "FORMAT_VERSION",
    "NPY_MAGIC",
    "Artifact",
    "LayerQ",
    "check_outside",
    "is_artifact_dir",
    "load_artifact",
    "npy_holds_objects",
    "save_artifact",
]

FORMAT = ARTIFACT_FORMAT
#: What a refusal to replace a directory that is not an artifact calls one.
ARTIFACT_WHAT = "a spinal-hw artifact directory"
#: Version 2 added the manifest's own digests; version 1 artifacts are refused.
FORMAT_VERSION = 2

#: SHA-256 of the canonical JSON (sorted keys, no spaces) of every other manifest field.
DIGEST_FIELD = "manifest_sha256"
#: SHA-256 of each top-level field and each layer, so that a refusal names what was edited.
SECTIONS_FIELD = "section_sha256"
_TOP_FIELDS = {"format": "str", "format_version": "int", "tool_version": "str",
               "config": "dict", "input": "dict", "layers": "list", "provenance": "dict",
               "files": "dict", SECTIONS_FIELD: "dict", DIGEST_FIELD: "str"}
#: The fields the section digests cover: every top-level field but the digests themselves.
_SECTIONS = tuple(k for k in _TOP_FIELDS if k not in (SECTIONS_FIELD, DIGEST_FIELD))
_LAYER_FIELDS = {"name": "str", "kind": "str", "source": "str", "norm": "bool", "n_in": "int",
                 "n_out": "int", "gain_shift": "int", "prod_shift": "int", "eps_int": "int",
                 "acc_bits": "int", "d_bits": "int", "p_bits": "int"}

#: The float spinal state_dict the artifact was quantised from (for the float backend).
FLOAT_MODEL = "float/spinal.pt"

#: The first bytes of every ``.npy`` file (``np.save``, formats 1.0 to 3.0): a file without
#: them is no array, though ``np.load`` takes it for a pickle.
NPY_MAGIC = b"\x93NUMPY"


def npy_holds_objects(f: IO[bytes]) -> bool:
    """Whether the ``.npy`` header at ``f``'s position declares Python objects (the data
    unread). np.load's refusal of an object array points at allow_pickle=, which no option
    of this tool sets: its callers name such an array themselves from this. A format version
    without a public header reader (3.0, a UTF-8 header) is left to np.load."""
    fmt = np.lib.format
    version = fmt.read_magic(f)
    read = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}.get(version)
    return read is not None and read(f)[2].hasobject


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
        """The float :class:`~quantize.spinal.SpinalSNN` this artifact came from."""
        from quantize.spinal import SpinalSNN, load_state_dict_file

        if self.path is None:
            raise ArtifactError("this artifact was not loaded from disk: no float model")
        path = self.path / FLOAT_MODEL
        return SpinalSNN.from_state_dict(load_state_dict_file(path), self.config.network,
                                         source=str(path))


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


def check_outside(out: str | Path, artifact: str | Path | None) -> None:
    """Refuse an output ``out`` inside the artifact directory ``artifact`` (``None``: no
    artifact given). Its manifest lists every file, so anything written there would make
    every later load refuse the artifact.

    Raises
    ------
    OutputError
        ``out`` is below ``artifact`` (links resolved).
    """
    if artifact is None:
        return
    root, path = resolve_path(artifact), resolve_path(out)
    # Unresolvable paths (a link loop) are refused by the writer and the reader.
    if root is not None and path is not None and root in path.parents:
        raise OutputError(f"{out}: is inside the artifact {artifact}, whose manifest lists "
                          f"every file: a file written there would make it unusable (give a "
                          f"path outside it)")


def _canonical(value: Any) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(",", ":")).encode()


def _digest(value: Any) -> str:
    return hashlib.sha256(_canonical(value)).hexdigest()


def _section_digests(body: dict[str, Any]) -> dict[str, str]:
    """SHA-256 of each top-level field and of each layer, to name what was edited."""
    out = {key: _digest(body[key]) for key in _SECTIONS if key != "layers" and key in body}
    layers = body.get("layers")
    out.update({f"layers[{i}]": _digest(entry) for i, entry in enumerate(layers)}
               if isinstance(layers, list) else {})
    return out


def save_artifact(artifact: Artifact, out: Path,
                  extra_files: Callable[[Path], None] | None = None, *,
                  force: bool = False, inputs: Iterable[str | Path | None] = ()) -> None:
    """Write ``artifact`` to ``out`` atomically.

    Parameters
    ----------
    artifact : Artifact
    out : Path
        The artifact directory. A previous artifact or an empty directory there is replaced
        once the new one is complete; anything else is refused (see ``force``).
    extra_files : callable, optional
        ``extra_files(root)`` adds files (the report, the float model) before the manifest
        lists and hashes every file.
    force : bool
        Replace an existing directory that is not an artifact (never a file).
    inputs : iterable of str, Path or None
        The files the caller read (checkpoint, calibration, config): ``out`` must not be
        one nor hold one, ``force`` or not.

    Raises
    ------
    OutputError
        ``out`` is a file, the working directory, an input or above one, or a directory
        that is not an artifact (without ``force``); nothing is written.
    """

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
            p.relative_to(root).as_posix(): sha256_file(p)
            for p in sorted(root.rglob("*")) if p.is_file()
        }
        body = {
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
        # Digests of what load_artifact will read back (tuples as lists, keys as strings).
        body = json.loads(json.dumps(body))
        body[SECTIONS_FIELD] = _section_digests(body)
        body[DIGEST_FIELD] = _digest(body)
        (root / ARTIFACT_MANIFEST).write_text(json.dumps(body, indent=2) + "\n")

    atomic_directory(Path(out), fill, owned=is_artifact_dir, force=force,
                     what=ARTIFACT_WHAT, inputs=inputs)


_KINDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "int": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "number": (lambda v: isinstance(v, int | float) and not isinstance(v, bool)
               and math.isfinite(v), "a finite number"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "str": (lambda v: isinstance(v, str), "a string"),
    "dict": (lambda v: isinstance(v, dict), "an object"),
    "list": (lambda v: isinstance(v, list), "a list"),
}


class _Manifest:
    """Typed access to the fields of one manifest; every error names the file and field."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, where: str, what: str) -> ArtifactError:
        return ArtifactError(f"{self.path}: field '{where}' {what}")

    def get(self, obj: dict[str, Any], key: str, kind: str, where: str = "") -> Any:
        name = f"{where}.{key}" if where else key
        if key not in obj:
            raise self.error(name, "is missing")
        check, expected = _KINDS[kind]
        value = obj[key]
        if not check(value):
            shown = repr(value)
            shown = shown if len(shown) <= 40 else shown[:37] + "..."
            raise self.error(name, f"is {shown}, expected {expected}")
        return value

    def choice(self, obj: dict[str, Any], key: str, allowed: tuple[str, ...],
               where: str) -> str:
        value = self.get(obj, key, "str", where)
        if value not in allowed:
            raise self.error(f"{where}.{key}", f"is {value!r}, expected one of "
                                               f"{', '.join(allowed)}")
        return value


def _check_version(man: _Manifest, manifest: dict[str, Any]) -> None:
    if manifest.get("format") != FORMAT:
        raise man.error("format", f"is {manifest.get('format')!r}, expected {FORMAT!r}")
    version = manifest.get("format_version")
    if isinstance(version, bool):
        raise man.error("format_version", f"is {version!r}, expected {FORMAT_VERSION}")
    if version == 1:
        raise man.error("format_version", f"is 1, expected {FORMAT_VERSION} (version 1 has "
                                          "no manifest digest): re-run spinal-hw quantize")
    if version != FORMAT_VERSION:
        raise man.error("format_version", f"is {version!r}, expected {FORMAT_VERSION}")


def _check_digests(man: _Manifest, manifest: dict[str, Any]) -> None:
    """Refuse a manifest edited after it was written, naming the edited fields."""
    body = {k: v for k, v in manifest.items() if k != DIGEST_FIELD}
    if _digest(body) == manifest[DIGEST_FIELD]:
        return
    stored = manifest[SECTIONS_FIELD]
    fresh = _section_digests(manifest)
    changed = sorted(k for k in stored.keys() | fresh.keys() if stored.get(k) != fresh.get(k))
    if changed:
        raise man.error(", ".join(changed), f"changed after the artifact was written (sha256 "
                                            f"differs from '{SECTIONS_FIELD}'); re-run "
                                            "spinal-hw quantize")
    raise man.error(DIGEST_FIELD, "differs from the manifest's content (the manifest was "
                                  "edited); re-run spinal-hw quantize")


def _check_files(man: _Manifest, root: Path, files: dict[str, Any]) -> None:
    """Every file in the directory listed, every listed file present and unchanged."""
    on_disk = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    on_disk.discard(ARTIFACT_MANIFEST)
    for rel in sorted(files.keys() - on_disk):
        kind = file_kind(root / rel)
        if kind is not None:
            raise ArtifactError(f"{root / rel}: listed in the manifest as a file, but is "
                                f"{kind}")
        raise ArtifactError(f"{root / rel}: listed in the manifest but missing")
    for rel in sorted(on_disk - files.keys()):
        raise ArtifactError(f"{root / rel}: not listed in the manifest's 'files' (a file added "
                            "to or renamed in the artifact; remove it or re-run spinal-hw "
                            "quantize)")
    for rel in sorted(files):
        digest = man.get(files, rel, "str", "files")
        if sha256_file(root / rel) != digest:
            raise ArtifactError(f"{root / rel}: sha256 differs from the manifest (file changed)")


def _array_fields(layer: dict[str, Any]) -> tuple[set[str], set[str]]:
    """The array fields a layer must have and those it may have (as the quantiser writes)."""
    must = {"weight", "bias", "beta", "scale"}
    if layer["kind"] == "lif":
        must.add("threshold")
    if layer["norm"]:
        must.add("rowsum")
        if layer["source"] == "spikes":
            must.add("gain_table")
    may = must | ({"out_bias"} if layer["kind"] == "integrator" else set())
    return must, may


def _load_layer(man: _Manifest, root: Path, files: dict[str, Any], entry: Any,
                where: str, numerics) -> LayerQ:
    if not isinstance(entry, dict):
        raise man.error(where, f"is {type(entry).__name__}, expected an object")
    scalars = {key: man.get(entry, key, kind, where) for key, kind in _LAYER_FIELDS.items()}
    man.choice(entry, "kind", ("lif", "integrator"), where)
    man.choice(entry, "source", ("input", "spikes", "counts"), where)
    for key in ("n_in", "n_out"):
        if scalars[key] < 1:
            raise man.error(f"{where}.{key}", f"is {scalars[key]}, expected at least 1")
    # What every quantised layer holds (quantize_spinal): a manifest that is resealed after
    # an edit passes the digests, and a negative or huge shift then ended the golden model
    # and the generator in exit 3 ('negative shift count', 'too many digits in integer').
    for key, (lo, hi) in _LAYER_BOUNDS.items():
        if not lo <= scalars[key] <= hi:
            raise man.error(f"{where}.{key}", f"is {scalars[key]}, expected an integer in "
                                              f"[{lo}, {hi}]")
    refs = man.get(entry, "arrays", "dict", where)
    must, may = _array_fields(entry)
    for name in sorted(must - refs.keys()):
        raise man.error(f"{where}.arrays.{name}", f"is missing (a {entry['kind']} layer with "
                                                  f"norm {entry['norm']} has one)")
    for name in sorted(refs.keys() - may):
        raise man.error(f"{where}.arrays.{name}", f"is unexpected (a {entry['kind']} layer "
                                                  f"with norm {entry['norm']} has none)")
    mems = man.get(entry, "mem", "dict", where)
    for name in mems:
        mem = man.get(mems, name, "dict", f"{where}.mem")
        for key in ("width", "depth"):
            man.get(mem, key, "int", f"{where}.mem.{name}")
        rel = man.get(mem, "file", "str", f"{where}.mem.{name}")
        if rel not in files:
            raise man.error(f"{where}.mem.{name}.file", f"is {rel!r}, which is not listed in "
                                                        "'files'")
    n_in, n_out = scalars["n_in"], scalars["n_out"]
    arrays = {}
    for name in (*ARRAY_FIELDS, "scale"):
        dtype = np.dtype(np.float64 if name == "scale" else np.int64)
        if name not in refs:
            arrays[name] = np.zeros(0, dtype=dtype)
            continue
        rel = man.get(refs, name, "str", f"{where}.arrays")
        if rel not in files:
            raise man.error(f"{where}.arrays.{name}", f"is {rel!r}, which is not listed in "
                                                      "'files'")
        try:
            values = np.load(root / rel, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise ArtifactError(f"{root / rel}: not a readable .npy array ({err})") from None
        shape = {"weight": (n_out, n_in), "gain_table": (n_in + 1,)}.get(name, (n_out,))
        if values.dtype != dtype or values.shape != shape:
            raise ArtifactError(f"{root / rel}: {values.dtype} {list(values.shape)} contradicts "
                                f"the manifest ({where}: {dtype} {list(shape)})")
        arrays[name] = values
    _check_words(root, refs, arrays, numerics, where)
    return LayerQ(**{k: v for k, v in scalars.items() if k not in ("n_in", "n_out")}, **arrays)


#: The range of each layer scalar the quantiser writes: shifts of an int64 datapath, widths
#: within the 53 bits the products are exact in (float64 in the golden model's contract).
_LAYER_BOUNDS = {"gain_shift": (0, 63), "prod_shift": (0, 63), "eps_int": (0, 1 << 62),
                 "acc_bits": (1, 53), "d_bits": (1, 53), "p_bits": (1, 53)}


def _check_words(root: Path, refs: dict[str, Any], arrays: dict[str, np.ndarray], numerics,
                 where: str) -> None:
    """Every integer array within the register it is stored in, and each row sum the sum of
    its weights: a resealed edit out of range ran, its words masked in the memory images, so
    that the RTL and the golden model disagreed with no word of why."""
    member = signed_range(numerics.membrane_bits)
    ranges = {"weight": signed_range(numerics.weight_bits), "bias": member, "threshold": member,
              "out_bias": member,
              "beta": (0, (1 << (numerics.beta_frac_bits + 1)) - 1),
              "gain_table": (0, (1 << numerics.gain_bits) - 1)}
    for name, (lo, hi) in ranges.items():
        values = arrays[name]
        if values.size and not (lo <= values.min() and values.max() <= hi):
            bad = int(values.min() if values.min() < lo else values.max())
            raise ArtifactError(f"{root / refs[name]}: holds {bad}, outside the register's "
                                f"[{lo}, {hi}] ({where}.{name})")
    rowsum = arrays["rowsum"]
    if rowsum.size and not np.array_equal(rowsum, arrays["weight"].sum(axis=1)):
        raise ArtifactError(f"{root / refs['rowsum']}: is not the sum of each row of "
                            f"{refs['weight']} ({where}.rowsum)")


def load_artifact(path: str | Path) -> Artifact:
    """Read and verify an artifact directory.

    Checked, each failure one :class:`ArtifactError` line naming the file or field: the
    format and version; the type of every manifest field; the manifest's own digest (an edit
    names the edited field or layer); that the directory holds exactly the listed files, each
    with its sha256; the config; each array's dtype and shape against ``n_in``, ``n_out``.
    The digests detect accidental and manual edits; they do not authenticate the writer.
    """
    root = Path(path)
    mpath = root / ARTIFACT_MANIFEST
    # A sealed directory of regular files: a FIFO there was opened and waited on forever, a
    # link to /dev/zero read until memory ran out.
    kind = file_kind(mpath)
    if kind is not None:
        raise ArtifactError(f"{mpath}: unreadable manifest ({kind}, expected a regular file)")
    try:
        manifest = json.loads(mpath.read_text())
    except FileNotFoundError:
        raise ArtifactError(f"{mpath}: no manifest (not a spinal-hw artifact directory)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ArtifactError(f"{mpath}: unreadable manifest ({err})") from None
    if not isinstance(manifest, dict):
        raise ArtifactError(f"{mpath}: is {type(manifest).__name__}, expected a JSON object")
    man = _Manifest(mpath)
    _check_version(man, manifest)
    for key in sorted(manifest.keys() - _TOP_FIELDS.keys()):
        raise man.error(key, "is unexpected")
    for key, kind in _TOP_FIELDS.items():
        man.get(manifest, key, kind)
    if not manifest["layers"]:
        raise man.error("layers", "is empty, expected one entry per layer")
    _check_digests(man, manifest)
    files = manifest["files"]
    _check_files(man, root, files)
    try:
        config = config_from_dict(manifest["config"], f"{mpath} field 'config'")
    except ConfigError as err:
        raise ArtifactError(str(err)) from None
    inp = manifest["input"]
    scale = man.get(inp, "scale", "number", "input")
    if not scale > 0:
        raise man.error("input.scale", f"is {scale!r}, expected a positive number")
    bits = man.get(inp, "bits", "int", "input")
    if bits != config.numerics.input_bits:
        raise man.error("input.bits", f"is {bits}, but config numerics.input_bits is "
                                      f"{config.numerics.input_bits}")
    man.get(inp, "layer_norm", "bool", "input")
    man.get(inp, "ln_eps", "number", "input")
    layers = tuple(_load_layer(man, root, files, entry, f"layers[{i}]", config.numerics)
                   for i, entry in enumerate(manifest["layers"]))
    return Artifact(config=config, input_scale=float(scale), layers=layers,
                    provenance=manifest["provenance"], path=root)
