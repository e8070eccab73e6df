"""Bad input never ends in a traceback, loses data or leaves anything half-written.

Property-based (Hypothesis): malformed checkpoints, configs, latents, manifests and datasets,
generated from valid ones by random damage, go through every command that reads them. For
each run the contract of ``spinal_hw.cli`` holds:

- the exit status is 0, 1 or 2 (3 is a bug in the tool, and so is a traceback);
- standard error holds at most one line;
- a run that fails leaves no output and no hidden temporary file behind;
- no file that existed before the run changed, except the output it was asked to write.

The ``ci`` profile (``make test``) is derandomised with a bounded example count; the
``nightly`` profile (``make fuzz``) draws many more, at random (``tests/conftest.py``).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from spinal_hw.cli import main

from .conftest import ROOT

NET = {"d_in": 8, "hidden": 8, "blocks": 1, "integrator": 8, "d_out": 3, "timesteps": 2}
SAMPLE = ROOT / "spinal_hw" / "data" / "sample"


@dataclass
class Outcome:
    code: int
    out: str
    err: str


def invoke(*args) -> Outcome:
    """``spinal-hw ARGS`` in this process, its output captured."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exit_:  # argparse's own exits (bad options)
            code = exit_.code
    return Outcome(int(code), out.getvalue(), err.getvalue())


def snapshot(root: Path) -> dict[str, str]:
    """sha256 of every file below ``root``, by relative path."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def check_contract(result: Outcome, before: dict[str, str], root: Path, output: Path) -> None:
    """The four promises of the module docstring, for one run in ``root``."""
    assert result.code in (0, 1, 2), f"exit {result.code}: {result.err}"
    assert len(result.err.splitlines()) <= 1, result.err
    after = snapshot(root)
    produced = str(output.relative_to(root))
    for name, digest in before.items():
        if name == produced or name.startswith(produced + "/"):
            continue
        assert after.get(name) == digest, f"{name} changed or vanished ({result.err})"
    leftovers = [p.name for p in root.rglob(".*") if "tmp" in p.name or ".old-" in p.name]
    assert not leftovers, leftovers
    if result.code == 2 and produced not in before:
        assert not output.exists(), f"{output} written by a failed run ({result.err})"


# -- fixtures: one valid instance of each input, made once -------------------------------
@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    """A config, checkpoint, artifact and latents of a tiny network, made by the CLI."""
    d = tmp_path_factory.mktemp("valid")
    (d / "net.yaml").write_text("network:\n" + "".join(f"  {k}: {v}\n" for k, v in NET.items()))
    assert invoke("init", "--config", d / "net.yaml", "-o", d / "ckpt.pt").code == 0
    assert invoke("quantize", d / "ckpt.pt", "--config", d / "net.yaml", "-o",
                  d / "art").code == 0
    assert invoke("latents", "--config", d / "net.yaml", "-n", 3, "-o", d / "x.npy").code == 0
    return d


def _fresh(tmp_path_factory, valid: Path, name: str) -> Path:
    """A new directory holding copies of the valid inputs (one per example)."""
    d = tmp_path_factory.mktemp(name)
    for item in ("net.yaml", "ckpt.pt", "x.npy"):
        shutil.copy(valid / item, d / item)
    shutil.copytree(valid / "art", d / "art")
    return d


JSON_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-2 ** 40, 2 ** 40),
                         st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
JSON_VALUES = st.recursive(JSON_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)


# -- checkpoints -> quantize --------------------------------------------------------------
@st.composite
def damaged_checkpoints(draw, state: dict[str, torch.Tensor]):
    """A checkpoint file's bytes: ``state`` with one random kind of damage."""
    keys = sorted(state)
    kind = draw(st.sampled_from(["drop", "extra", "reshape", "nonfinite", "dtype", "value",
                                 "container", "truncate", "bytes"]))
    state = dict(state)
    key = draw(st.sampled_from(keys))
    if kind == "drop":
        del state[key]
    elif kind == "extra":
        state[draw(st.sampled_from(keys)) + draw(st.sampled_from(["_x", ".extra"]))] = \
            torch.zeros(1)
    elif kind == "reshape":
        shape = draw(st.lists(st.integers(0, 9), max_size=3))
        state[key] = torch.zeros(shape)
    elif kind == "nonfinite":
        t = state[key].clone().float()
        if t.numel():
            t.view(-1)[0] = draw(st.sampled_from([float("nan"), float("inf")]))
        state[key] = t
    elif kind == "dtype":
        state[key] = state[key].to(draw(st.sampled_from([torch.int64, torch.bool,
                                                         torch.float16, torch.complex64])))
    elif kind == "value":
        state[key] = draw(st.one_of(st.integers(), st.text(max_size=4), st.none()))
    buf = io.BytesIO()
    if kind == "container":
        torch.save(draw(st.sampled_from([[1, 2], torch.zeros(3), 7, {}, {"state_dict": 3}])),
                   buf)
    else:
        torch.save(state, buf)
    data = buf.getvalue()
    if kind == "truncate":
        data = data[:draw(st.integers(0, len(data) - 1))]
    elif kind == "bytes":
        data = draw(st.binary(max_size=64))
    return data


def test_damaged_checkpoints_are_refused_in_one_line(valid, tmp_path_factory):
    state = torch.load(valid / "ckpt.pt", weights_only=True)

    @given(data=damaged_checkpoints(state))
    def run(data):
        d = _fresh(tmp_path_factory, valid, "ckpt")
        (d / "bad.pt").write_bytes(data)
        before = snapshot(d)
        result = invoke("quantize", d / "bad.pt", "--config", d / "net.yaml", "-o", d / "out")
        check_contract(result, before, d, d / "out")

    run()


# -- configs -> latents, quantize ---------------------------------------------------------
SECTIONS = {
    "network": [*NET, "residual", "layer_norm", "persistent_state", "ln_eps"],
    "numerics": ["input_bits", "weight_bits", "membrane_bits", "beta_frac_bits", "gain_bits",
                 "rsqrt_frac_bits", "input_clip_percentile", "membrane_headroom_bits"],
    "array": ["columns", "clock_mhz", "dataflow"],
}
FIELD_VALUES = st.one_of(st.integers(-3, 70), st.sampled_from([0, 1, 2, 4096, 10 ** 9]),
                         st.floats(-1e3, 1e3), st.booleans(), st.none(), st.text(max_size=5),
                         st.lists(st.integers(0, 3), max_size=2))


@st.composite
def damaged_configs(draw):
    """The bytes of a YAML config: valid text with random fields, or broken text."""
    kind = draw(st.sampled_from(["fields", "fields", "not-utf8", "duplicate", "shape",
                                 "syntax"]))
    if kind == "not-utf8":
        return b"network:\n  d_in: 8\n  # \xff\xfe caf\xe9\n"
    if kind == "duplicate":
        return b"network:\n  d_in: 8\n  hidden: 8\n  d_in: 9\n"
    if kind == "syntax":
        return draw(st.sampled_from([b"network: [1, 2\n", b"\t- x: : :\n", b"network:\n d\n"]))
    if kind == "shape":
        doc = draw(st.one_of(JSON_SCALARS, st.lists(JSON_SCALARS, max_size=3),
                             st.dictionaries(st.sampled_from(sorted(SECTIONS)), JSON_SCALARS,
                                             max_size=2)))
        return json.dumps(doc).encode()
    doc: dict = {"network": dict(NET)}
    for _ in range(draw(st.integers(1, 4))):
        section = draw(st.sampled_from(sorted(SECTIONS)))
        doc.setdefault(section, {})[draw(st.sampled_from(SECTIONS[section]))] = \
            draw(FIELD_VALUES)
    return json.dumps(doc).encode()  # JSON is YAML


def test_damaged_configs_are_refused_in_one_line(valid, tmp_path_factory):
    @given(data=damaged_configs(), command=st.sampled_from(["latents", "quantize"]))
    def run(data, command):
        d = _fresh(tmp_path_factory, valid, "cfg")
        (d / "bad.yaml").write_bytes(data)
        before = snapshot(d)
        if command == "latents":
            out = d / "x2.npy"
            result = invoke("latents", "--config", d / "bad.yaml", "-n", 2, "-o", out)
        else:
            out = d / "out"
            result = invoke("quantize", d / "ckpt.pt", "--config", d / "bad.yaml", "-o", out)
        check_contract(result, before, d, out)

    run()


# -- latents -> run, quantize --calib -----------------------------------------------------
@st.composite
def damaged_latents(draw):
    """The bytes of a latents file: an array of any shape and type, or not an array."""
    kind = draw(st.sampled_from(["array", "array", "array", "npz", "empty", "bytes",
                                 "object"]))
    if kind == "empty":
        return b""
    if kind == "bytes":
        return draw(st.binary(max_size=64))
    buf = io.BytesIO()
    if kind == "object":
        np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        return buf.getvalue()
    dims = st.sampled_from([0, 1, 2, 3, NET["timesteps"], NET["d_in"]])
    shape = draw(st.one_of(st.lists(dims, max_size=4).map(tuple),
                           st.tuples(st.integers(0, 3), dims, dims)))
    dtype = draw(st.sampled_from([np.float32, np.float64, np.int32, np.bool_, np.complex64,
                                  np.float16]))
    array = draw(hnp.arrays(dtype, shape, elements=None if dtype is np.bool_ else
                            hnp.from_dtype(np.dtype(dtype), allow_nan=True,
                                           allow_infinity=True)))
    if kind == "npz":
        np.savez(buf, x=array)
    else:
        np.save(buf, array)
    return buf.getvalue()


def test_damaged_latents_are_refused_in_one_line(valid, tmp_path_factory):
    @given(data=damaged_latents(),
           command=st.sampled_from(["golden", "float", "emulation", "calib"]))
    def run(data, command):
        d = _fresh(tmp_path_factory, valid, "lat")
        (d / "bad.npy").write_bytes(data)
        before = snapshot(d)
        if command == "calib":
            out = d / "out"
            result = invoke("quantize", d / "ckpt.pt", "--config", d / "net.yaml", "--calib",
                            d / "bad.npy", "-o", out)
        else:
            out = d / "r.npz"
            result = invoke("run", "--artifact", d / "art", "--backend", command, "--latents",
                            d / "bad.npy", "-o", out)
        check_contract(result, before, d, out)

    run()


# -- artifacts -> run, generate -----------------------------------------------------------
def _paths(node, prefix=()):
    """Every path into a JSON document (keys and list indices)."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


@st.composite
def artifact_damage(draw, manifest: dict, files: list[str]):
    """One random change to an artifact directory: ``(kind, argument)``."""
    kind = draw(st.sampled_from(["field", "field", "delete-field", "drop-file",
                                 "extra-file", "flip-byte", "manifest-bytes"]))
    if kind in ("field", "delete-field"):
        path = draw(st.sampled_from([p for p in _paths(manifest) if p]))
        return kind, (path, draw(JSON_VALUES))
    if kind == "extra-file":
        return kind, draw(st.sampled_from(["arrays/extra.npy", "notes.txt", "mem/x.hex"]))
    if kind == "manifest-bytes":
        return kind, draw(st.binary(max_size=32))
    return kind, (draw(st.sampled_from(files)), draw(st.integers(0, 10 ** 6)))


def _apply(root: Path, kind: str, arg) -> None:
    mpath = root / "manifest.json"
    if kind in ("field", "delete-field"):
        (path, value) = arg
        manifest = json.loads(mpath.read_text())
        node = manifest
        for step in path[:-1]:
            node = node[step]
        if kind == "field":
            node[path[-1]] = value
        else:
            del node[path[-1]]
        mpath.write_text(json.dumps(manifest))
    elif kind == "extra-file":
        (root / arg).parent.mkdir(parents=True, exist_ok=True)
        (root / arg).write_bytes(b"\x93NUMPY extra")
    elif kind == "manifest-bytes":
        mpath.write_bytes(arg)
    elif kind == "drop-file":
        (root / arg[0]).unlink()
    else:
        path, offset = root / arg[0], arg[1]
        data = bytearray(path.read_bytes())
        data[offset % len(data)] ^= 0x01
        path.write_bytes(bytes(data))


def test_damaged_artifacts_are_refused_in_one_line(valid, tmp_path_factory):
    manifest = json.loads((valid / "art" / "manifest.json").read_text())
    files = sorted(str(p.relative_to(valid / "art")) for p in (valid / "art").rglob("*")
                   if p.is_file())

    @given(damage=artifact_damage(manifest, files),
           command=st.sampled_from(["run", "run", "generate", "verify"]))
    def run(damage, command):
        d = _fresh(tmp_path_factory, valid, "art")
        _apply(d / "art", *damage)
        before = snapshot(d)
        if command == "run":
            out = d / "r.npz"
            result = invoke("run", "--artifact", d / "art", "--backend", "golden",
                            "--latents", d / "x.npy", "-o", out)
        elif command == "generate":
            out = d / "rtl"
            result = invoke("generate", "--artifact", d / "art", "-o", out)
        else:
            out = d / "never"
            result = invoke("verify", "--artifact", d / "art", "--sim", "amaranth",
                            "--vectors", 1, "--json")
        check_contract(result, before, d, out)
        # Integrity: a changed artifact is never used as if it were the one quantised.
        assert result.code == 2, f"a damaged artifact ran ({damage[0]})"

    run()


def _reseal(root: Path, edit) -> None:
    """``edit(manifest, root)``, then every file digest and the manifest's own recomputed:
    an artifact edited by someone who knows the format, which the digests let through."""
    from quantize.artifact import DIGEST_FIELD, SECTIONS_FIELD, _digest, _section_digests
    from spinal_hw.fsutil import sha256_file

    manifest = json.loads((root / "manifest.json").read_text())
    edit(manifest, root)
    manifest["files"] = {p.relative_to(root).as_posix(): sha256_file(p)
                         for p in sorted(root.rglob("*"))
                         if p.is_file() and p.name != "manifest.json"}
    body = {k: v for k, v in manifest.items() if k not in (SECTIONS_FIELD, DIGEST_FIELD)}
    body[SECTIONS_FIELD] = _section_digests(body)
    body[DIGEST_FIELD] = _digest(body)
    (root / "manifest.json").write_text(json.dumps(body))


def _bump_array(layer: int, name: str, value: int | None):
    """An edit that sets element 0 of ``layers[layer]``'s array ``name`` (adds 1 if None)."""
    def edit(manifest, root):
        path = root / manifest["layers"][layer]["arrays"][name]
        values = np.load(path)
        values.reshape(-1)[0] = values.reshape(-1)[0] + 1 if value is None else value
        np.save(path, values)
    return edit


def _set_field(layer: int, key: str, value: int):
    def edit(manifest, root):
        manifest["layers"][layer][key] = value
    return edit


@pytest.mark.parametrize("edit, expected", [
    (_set_field(1, "prod_shift", -3),
     "manifest.json: field 'layers[1].prod_shift' is -3, expected an integer in [0, 63]"),
    (_set_field(1, "prod_shift", 10 ** 30),
     f"manifest.json: field 'layers[1].prod_shift' is {10 ** 30}, expected an integer in "
     "[0, 63]"),
    (_set_field(0, "acc_bits", 0),
     "manifest.json: field 'layers[0].acc_bits' is 0, expected an integer in [1, 53]"),
    (_bump_array(0, "weight", 1000),
     "lif_in.weight.npy: holds 1000, outside the register's [-128, 127] (layers[0].weight)"),
    (_bump_array(0, "beta", -5),
     "lif_in.beta.npy: holds -5, outside the register's [0, 8191] (layers[0].beta)"),
    (_bump_array(1, "rowsum", None),
     "mlp_resnet_blocks_0_ffn_2.rowsum.npy: is not the sum of each row of "
     "arrays/mlp_resnet_blocks_0_ffn_2.weight.npy (layers[1].rowsum)")])
def test_a_resealed_artifact_out_of_range_is_refused(valid, tmp_path, edit, expected):
    """An artifact edited and resealed (every digest recomputed, as the format lets anyone
    who reads it do) passed load_artifact: a negative or huge shift then ended run and
    generate in exit 3 ('negative shift count', 'too many digits in integer'), and a word
    outside its register (a weight of 1000 in 8 bits, a negative decay, a row sum that is
    not its row's) ran, masked in the memory images, so that the RTL and the golden model
    disagreed without a word. Each is refused on load, naming the file and field, exit 2."""
    art = tmp_path / "art"
    shutil.copytree(valid / "art", art)
    _reseal(art, edit)
    for args in (["run", "--backend", "golden", "--latents", valid / "x.npy", "-o",
                  tmp_path / "r.npz"], ["generate", "-o", tmp_path / "g"]):
        result = invoke(*args, "--artifact", art)
        assert result.code == 2 and len(result.err.splitlines()) == 1, (args, result.err)
        assert f"{art}/" in result.err and expected in result.err, result.err
    assert sorted(os.listdir(tmp_path)) == ["art"]


@pytest.mark.parametrize("value", [0.0, 3.0e38])
def test_calibration_latents_that_set_no_scale_name_their_file(valid, tmp_path, value):
    """`quantize ckpt.pt --calib zeros.npy` (or latents equal across each token, which the
    LayerNorm makes zero) said "ckpt.pt: calibration latents are all zero after
    normalisation", naming the checkpoint for the latents' fault. The --calib file is
    named: exit 2, nothing written."""
    calib = tmp_path / "flat.npy"
    np.save(calib, np.full((3, NET["timesteps"], NET["d_in"]), value, dtype=np.float32))
    result = invoke("quantize", valid / "ckpt.pt", "--config", valid / "net.yaml", "--calib",
                    calib, "-o", tmp_path / "a")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert (f"error: {calib}: calibration latents are all zero after normalisation: cannot "
            "set the input scale") in result.err, result.err
    assert sorted(os.listdir(tmp_path)) == ["flat.npy"]


# -- datasets -> cosim --------------------------------------------------------------------
def _sample_episode(root: Path) -> Path:
    """Episode 0 of the shipped sample recording, alone, under ``root``."""
    ds = root / "ds"
    shutil.copytree(SAMPLE / "meta", ds / "meta")
    info = json.loads((ds / "meta" / "info.json").read_text())
    frames = None
    for name in ("episodes.jsonl", "episodes_stats.jsonl"):
        lines = (ds / "meta" / name).read_text().splitlines()[:1]
        (ds / "meta" / name).write_text(lines[0] + "\n")
        if name == "episodes.jsonl":
            frames = json.loads(lines[0])["length"]
    info.update(total_episodes=1, total_frames=frames, total_videos=1, splits={"train": "0:1"})
    (ds / "meta" / "info.json").write_text(json.dumps(info))
    for sub in ("data", "videos"):
        for f in (SAMPLE / sub).rglob("*episode_000000*"):
            dest = ds / f.relative_to(SAMPLE)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(f, dest)
    return ds


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """One recorded episode and the default policy's artifact quantised on it."""
    d = tmp_path_factory.mktemp("episode")
    ds = _sample_episode(d)
    result = invoke("cosim", "--dataset", ds, "--backend", "golden", "--max-steps", 2,
                    "--out", d / "first")
    assert result.code == 0, result.err
    return ds, d / "first" / "artifact"


@st.composite
def dataset_damage(draw, info: dict):
    """One random change to a dataset: ``(kind, argument)``."""
    kind = draw(st.sampled_from(["info-field", "info-field", "fps", "info-bytes",
                                 "drop-file", "truncate-file", "episodes-line"]))
    if kind == "info-field":
        path = draw(st.sampled_from([p for p in _paths(info) if p]))
        return kind, (path, draw(JSON_VALUES))
    if kind == "fps":
        return kind, draw(st.sampled_from([info["fps"] * 2, info["fps"] / 3, 0, -5]))
    if kind == "info-bytes":
        return kind, draw(st.sampled_from([b"\xff\xfe{}", b"", b"{\"fps\": ", b"[]"]))
    if kind == "episodes-line":
        return kind, draw(JSON_VALUES)
    return kind, draw(st.sampled_from(["data", "videos", "meta/stats.json",
                                       "meta/tasks.jsonl"]))


def _damage_dataset(ds: Path, kind: str, arg) -> None:
    ipath = ds / "meta" / "info.json"
    if kind == "info-field":
        path, value = arg
        info = json.loads(ipath.read_text())
        node = info
        for step in path[:-1]:
            node = node[step]
        node[path[-1]] = value
        ipath.write_text(json.dumps(info))
    elif kind == "fps":
        info = json.loads(ipath.read_text())
        info["fps"] = arg
        ipath.write_text(json.dumps(info))
    elif kind == "info-bytes":
        ipath.write_bytes(arg)
    elif kind == "episodes-line":
        (ds / "meta" / "episodes.jsonl").write_text(json.dumps(arg) + "\n")
    else:
        target = ds / arg
        files = [target] if target.is_file() else [f for f in target.rglob("*") if f.is_file()]
        for f in files:
            if kind == "drop-file":
                f.unlink()
            else:
                f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


def test_damaged_datasets_are_refused_in_one_line(episode, tmp_path_factory):
    ds, artifact = episode
    info = json.loads((ds / "meta" / "info.json").read_text())

    # A cosim run takes seconds, not milliseconds: a quarter of the profile's examples.
    @settings(max_examples=max(4, settings.default.max_examples // 4))
    @given(damage=dataset_damage(info))
    def run(damage):
        d = tmp_path_factory.mktemp("ds")
        shutil.copytree(ds, d / "ds")
        _damage_dataset(d / "ds", *damage)
        before = snapshot(d)
        out = d / "co"
        result = invoke("cosim", "--dataset", d / "ds", "--backend", "golden", "--artifact",
                        artifact, "--max-steps", 2, "--out", out)
        check_contract(result, before, d, out)
        if damage[0] == "fps" or (damage[0] == "info-bytes"):
            assert result.code == 2, f"{damage}: accepted ({result.err})"

    run()


@pytest.mark.parametrize("rows, expected", [
    ("\n\n", "lists no episode (expected one JSON row per episode, with episode_index and "
             "length)"),
    ("twice", "episode 0 is listed twice (one row per episode)")])
@pytest.mark.parametrize("command", [
    ["smoothness"], ["policy-latents", "-o", "out.npy"],
    ["cosim", "--backend", "golden", "--max-steps", 2, "-o", "out"],
    ["train", "--config", "compact", "--steps", 1, "-o", "out"]])
def test_an_episode_list_of_none_or_one_twice_is_named(tmp_path, monkeypatch, command, rows,
                                                       expected):
    """An empty meta/episodes.jsonl ended smoothness in exit 3 (max() of no episode); an
    episode listed twice was replayed twice by default, and cosim refused it as given twice
    to --episodes, which was not given. Both are the dataset's fault, named in its file:
    exit 2, one line, nothing written."""
    ds = _sample_episode(tmp_path)
    listing = ds / "meta" / "episodes.jsonl"
    listing.write_text(rows if rows != "twice" else listing.read_text() * 2)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    result = invoke(*command, "--dataset", ds)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"{listing}: {expected}" in result.err, result.err
    assert snapshot(tmp_path) == before and sorted(os.listdir(tmp_path)) == ["ds"]


@pytest.mark.parametrize("field, value, expected", [
    ("tasks", "Put the cube", 'tasks must be a list of instructions (text), not "Put the '
                              'cube"'),
    ("tasks", [5], "tasks must be a list of instructions (text), not [5]"),
    ("episode_index", 0.7, "episode_index must be a non-negative integer, not 0.7"),
    ("episode_index", -3, "episode_index must be a non-negative integer, not -3"),
    ("length", True, "length must be a non-negative integer, not true")])
def test_an_episode_row_of_other_types_is_named(tmp_path, monkeypatch, field, value,
                                                expected):
    """A row of meta/episodes.jsonl was read with int() and tuple(): a task given as one
    string became its letters (the policy read the task "P"), an index of 0.7 episode 0,
    true a length of 1, each exit 0; a task that was no string ended in exit 3. The row's
    types are checked when the dataset opens: exit 2, naming the file, row and field."""
    ds = _sample_episode(tmp_path)
    listing = ds / "meta" / "episodes.jsonl"
    row = json.loads(listing.read_text())
    listing.write_text(json.dumps({**row, field: value}) + "\n")
    monkeypatch.chdir(tmp_path)
    result = invoke("smoothness", "--dataset", ds)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"{listing}: row 1: {expected}" in result.err, result.err


@pytest.mark.parametrize("bounds, shown", [
    ("swapped", None), ((-1e308, 1e308), "[-1e+308, 1e+308] (element 0)")])
def test_an_action_range_that_is_none_is_named(tmp_path, monkeypatch, bounds, shown):
    """meta/stats.json with q01 above q99 flipped the sign of every normalised action,
    exit 0; a range past float64 (q01 -1e308, q99 1e308) made them NaN with numpy's
    warnings on five lines of stderr. Refused when the mapping reads the bounds."""
    ds = _sample_episode(tmp_path)
    stats_path = ds / "meta" / "stats.json"
    stats = json.loads(stats_path.read_text())
    entry = stats["action.delta_eef_position"]
    if bounds == "swapped":
        entry["q01"], entry["q99"] = entry["q99"], entry["q01"]
        shown = f"[{entry['q01'][0]:g}, {entry['q99'][0]:g}] (element 0)"
    else:
        entry["q01"], entry["q99"] = [bounds[0]] * 3, [bounds[1]] * 3
    stats_path.write_text(json.dumps(stats))
    monkeypatch.chdir(tmp_path)
    result = invoke("smoothness", "--dataset", ds)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert (f"{stats_path}: q01/q99 of column 'action.delta_eef_position' must be an "
            f"ordered, finite range, not {shown}") in result.err, result.err


@pytest.mark.parametrize("camera", ["video.nope", None])
@pytest.mark.parametrize("command", [
    ["smoothness"], ["policy-latents", "-o", "out.npy"],
    ["cosim", "--backend", "golden", "--max-steps", 2, "-o", "out"],
    ["train", "--config", "compact", "--steps", 1, "-o", "out"]])
def test_a_mapping_camera_the_dataset_lacks_names_the_mapping(tmp_path, monkeypatch, command,
                                                             camera):
    """A --mapping whose camera is none of the dataset's was found when the first frame was
    decoded and called a fault of info.json ("info.json: no camera feature 'None'" for a
    mapping without one). Refused before the policy loads, naming the mapping: exit 2."""
    shipped = ROOT / "spinal_hw" / "configs" / "mappings" / "spinal_arm7_pick_place.yaml"
    lines = [line for line in shipped.read_text().splitlines()
             if not line.startswith("camera:")]
    mapping = tmp_path / "m.yaml"
    mapping.write_text("\n".join(lines + ([f"camera: {camera}"] if camera else [])) + "\n")
    monkeypatch.chdir(tmp_path)
    result = invoke(*command, "--dataset", SAMPLE, "--mapping", mapping)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    said = ("gives no field 'camera'" if camera is None else
            f"camera 'video.nope' is not a camera feature of {SAMPLE / 'meta' / 'info.json'}")
    assert (f"{mapping}: {said} (the policy reads the frames of one of "
            "['video.front_view'])") in result.err, result.err
    assert sorted(os.listdir(tmp_path)) == ["m.yaml"]


# -- run results -> compare ---------------------------------------------------------------
@st.composite
def damaged_results(draw, good: dict[str, np.ndarray]):
    """The bytes of a run result: ``good`` with one array replaced, dropped or re-typed."""
    kind = draw(st.sampled_from(["array", "array", "drop", "bytes", "plain"]))
    arrays = dict(good)
    key = draw(st.sampled_from(sorted(arrays)))
    if kind == "drop":
        del arrays[key]
    elif kind == "array":
        shape = draw(st.sampled_from([arrays[key].shape, (0, *arrays[key].shape[1:]), (2,),
                                      ()]))
        dtype = draw(st.sampled_from([np.int64, np.float64, np.bool_, np.int8]))
        arrays[key] = draw(hnp.arrays(dtype, shape))
    elif kind == "bytes":
        return draw(st.binary(max_size=48))
    buf = io.BytesIO()
    if kind == "plain":
        np.save(buf, arrays[key])
    else:
        np.savez(buf, **arrays)
    return buf.getvalue()


def test_damaged_results_are_refused_in_one_line(valid, tmp_path_factory):
    d = tmp_path_factory.mktemp("results")
    assert invoke("run", "--artifact", valid / "art", "--backend", "golden", "--latents",
                  valid / "x.npy", "-o", d / "good.npz").code == 0
    with np.load(d / "good.npz") as data:
        good = {k: data[k] for k in data.files}

    @given(data=damaged_results(good), first=st.booleans())
    def run(data, first):
        (d / "bad.npz").write_bytes(data)
        before = snapshot(d)
        pair = (d / "bad.npz", d / "good.npz") if first else (d / "good.npz", d / "bad.npz")
        result = invoke("compare", *pair, "--json")
        check_contract(result, before, d, d / "never")
        if result.code in (0, 1):
            assert json.loads(result.out)["elements"] > 0

    run()


# -- policy checkpoints -> cosim ----------------------------------------------------------
def test_damaged_policies_are_refused_in_one_line(episode, tmp_path_factory):
    ds, artifact = episode
    state = torch.load(ROOT / "spinal_hw" / "policies" / "compact.pt", weights_only=True)

    @settings(max_examples=max(4, settings.default.max_examples // 4))
    @given(data=damaged_checkpoints(state))
    def run(data):
        d = tmp_path_factory.mktemp("policy")
        (d / "bad.pt").write_bytes(data)
        before = snapshot(d)
        out = d / "co"
        result = invoke("cosim", "--dataset", ds, "--policy", d / "bad.pt", "--backend",
                        "golden", "--artifact", artifact, "--max-steps", 1, "--out", out)
        check_contract(result, before, d, out)

    run()


# -- lockstep: the design descriptions it reads and its counts ----------------------------
COMPACT_RTL = ROOT / "rtl" / "compact"


def _design_dir(root: Path, edit=None, top: str = "spinal_accel") -> Path:
    """A generate-shaped directory: rtl/compact's description (edited by ``edit``) and a
    Verilog file, both named after ``top``."""
    root.mkdir()
    info = json.loads((COMPACT_RTL / "spinal_accel.json").read_text())
    info["top"] = top
    if edit:
        edit(info)
    (root / f"{top}.json").write_text(json.dumps(info))
    (root / f"{top}.v").write_text(f"module {top}(input wire clk);\nendmodule\n")
    return root


def _no_build(monkeypatch):
    """Stop lockstep where it would start Verilator, keeping the sources it was given."""
    import sim.equivalence

    built = []

    def build(srcs, *args, **kwargs):
        built.append({Path(s).name: Path(s).read_text() for s in srcs})
        raise sim.equivalence.SimulatorError("stopped before the build")

    monkeypatch.setattr(sim.equivalence.compiled, "build_executable", build)
    return built


@pytest.mark.parametrize("field, value", [
    ("ports", "clk,rst"), ("ports", [{"name": "clk"}]), ("ports", [7]),
    ("ports", [{"name": "clk", "direction": "in", "width": 0}]),
    ("ports", [{"name": "clk", "direction": "in", "width": True}]),
    ("ports", [{"name": "a b", "direction": "in", "width": 1}]),
    ("ports", [{"name": "clk", "direction": "sideways", "width": 1}]),
    ("parameters", [1]), ("parameters", {"beats_per_row": 0}),
    ("parameters", {"beats_per_row": "two"}),
])
def test_lockstep_refuses_a_damaged_description_in_one_line(tmp_path, monkeypatch, field,
                                                           value):
    """`spinal_accel.json` with ports that are not records of a name, a direction and a
    width, or parameters that are not a mapping: lockstep stopped with a KeyError,
    TypeError or AttributeError (exit 3), or wrote them into the bench's Verilog. Exit 2
    now, naming the file, before anything is built."""
    built = _no_build(monkeypatch)
    good = _design_dir(tmp_path / "good")
    bad = _design_dir(tmp_path / "bad", lambda info: info.__setitem__(field, value))
    for pair in ((good, bad), (bad, good)):
        result = invoke("lockstep", *pair, "--cycles", 10)
        assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
        assert f"{bad / 'spinal_accel.json'}: " in result.err and field[:4] in result.err
    assert built == []


def test_lockstep_names_a_shell_and_a_file_for_what_they_are(tmp_path, monkeypatch):
    """`lockstep DESIGN SHELL` (a `generate --shell axi` output) said the shell directory's
    spinal_accel.json was not a description, and `lockstep DESIGN FILE` named FILE/..."""
    built = _no_build(monkeypatch)
    good = _design_dir(tmp_path / "good")
    shell = _design_dir(tmp_path / "shell", lambda info: info.__setitem__("shell", {}),
                        top="spinal_axi")
    result = invoke("lockstep", good, shell, "--cycles", 10)
    assert result.code == 2 and "an AXI shell" in result.err, result.err
    result = invoke("lockstep", good, good / "spinal_accel.v", "--cycles", 10)
    assert result.code == 2 and f"{good / 'spinal_accel.v'}: not a directory" in result.err
    assert built == []


def test_lockstep_reads_a_design_generated_with_a_name(tmp_path, monkeypatch):
    """`generate --name foo` writes foo_accel.json: lockstep looked for spinal_accel.json
    alone and refused the directory. It reads the description naming its top now."""
    built = _no_build(monkeypatch)
    design = _design_dir(tmp_path / "foo", top="foo_accel")
    result = invoke("lockstep", design, design, "--cycles", 10)
    assert result.code == 2 and "stopped before the build" in result.err, result.err
    (sources,) = built
    assert "module gold_foo_accel(" in sources["gold_foo_accel.v"]
    assert "gate_foo_accel g_dut" not in sources["lockstep.v"]
    assert "gold_foo_accel g_dut" in sources["lockstep.v"]


def test_lockstep_cycles_past_64_bits_are_refused_before_running(monkeypatch):
    """`--cycles 99999999999999999999999`: the bench's strtoull saturated it to 2**64 - 1
    without a word, and the run went on to the 600 s timeout. Exit 2 before anything runs."""
    import sim.equivalence

    def never(*args, **kwargs):
        raise AssertionError("ran")

    monkeypatch.setattr(sim.equivalence, "lockstep", never)
    for cycles in (2 ** 63, 10 ** 23):
        result = invoke("lockstep", COMPACT_RTL, COMPACT_RTL, "--cycles", cycles)
        assert result.code == 2, result.err
        assert "argument --cycles: must be at most 2**63 - 1" in result.err


# -- estimate and explore: the synthesis cache is an output ------------------------------
@pytest.mark.parametrize("where", ["", "sub/cache"])
@pytest.mark.parametrize("command", ["estimate", "explore"])
def test_a_synthesis_cache_in_the_artifact_is_refused_before_synthesis(valid, tmp_path,
                                                                      monkeypatch, command,
                                                                      where):
    """`estimate --artifact art --cache art` (or below it) synthesised, then wrote its cache
    entries into the sealed artifact, which every later command refused for its extra
    files. Exit 2 before anything is synthesised or written."""
    import spinal_hw.estimate
    import spinal_hw.size

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.estimate, "estimate", never)
    monkeypatch.setattr(spinal_hw.size, "confirm_by_synthesis", never)
    art = tmp_path / "art"
    shutil.copytree(valid / "art", art)
    before = snapshot(art)
    cache = art / where if where else art
    args = (["estimate", "--no-fmax", "--families", "ice40"] if command == "estimate" else
            ["explore", "--latency-budget-ms", 100, "--families", "ice40", "-o",
             tmp_path / "ex"])
    result = invoke(*args, "--config", valid / "net.yaml", "--artifact", art, "--cache", cache)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"--cache: {cache}: " in result.err and "inside the artifact" in result.err
    assert snapshot(art) == before and not (tmp_path / "ex").exists()


@pytest.mark.parametrize("command", [
    ["size", "--latency-budget-ms", 10, "--sim", "none", "-o"],
    ["explore", "--latency-budget-ms", 10, "-o"],
    ["estimate", "--no-fmax", "--json", "--cache"],
])
@pytest.mark.parametrize("text", ["", "network:\n  timesteps: 4\n"])
def test_a_config_without_a_whole_network_is_named(tmp_path, command, text):
    """`size --config empty.yaml` (no network, no --artifact) said "section 'network' must
    give ..." without naming the file it meant."""
    (tmp_path / "net.yaml").write_text(text)
    result = invoke(*command, tmp_path / "out", "--config", tmp_path / "net.yaml")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"{tmp_path / 'net.yaml'}: section 'network' must give d_in" in result.err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [
    ["size", "--latency-budget-ms", 10, "--sim", "none"],
    ["size", "--fastest", "--sim", "none"],
    ["explore", "--latency-budget-ms", 10],
])
def test_a_family_the_device_contradicts_is_refused(valid, tmp_path, command):
    """`size --device LFE5U-85F --family ice40` sized for the ECP5 (the device's family)
    and said nothing of --family; refused now, naming both. The device's own family is
    accepted."""
    base = [*command, "--config", valid / "net.yaml", "--device", "LFE5U-85F"]
    result = invoke(*base, "--family", "ice40", "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--family ice40" in result.err and "LFE5U-85F" in result.err and "ecp5" in result.err
    assert not (tmp_path / "out").exists()
    if command[0] == "size":
        result = invoke(*base, "--family", "ecp5", "-o", tmp_path / "ok", "--json")
        assert result.code == 0 and json.loads(result.out)["family"] == "ecp5", result.err


def test_verify_vector_without_waves_is_refused(valid, monkeypatch):
    """`verify --vector 5` without --waves verified every vector and said nothing of
    --vector (it picks the one vector --waves records); refused before anything runs."""
    import sim.verify

    def never(*args, **kwargs):
        raise AssertionError("verified")

    monkeypatch.setattr(sim.verify, "verify", never)
    result = invoke("verify", "--artifact", valid / "art", "--sim", "amaranth", "--vectors",
                    2, "--vector", 5)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--vector" in result.err and "--waves" in result.err


def test_estimate_vectors_past_memory_are_refused_before_synthesis(valid, monkeypatch):
    """`estimate --vectors 1000000000000` synthesised every family (minutes when cold)
    and only then ran out of memory drawing the energy figures' vectors. The activity is
    drawn first now: exit 2 before any synthesis; a count past the bound of every vector
    option (MAX_VECTORS) is the parser's to refuse, naming the option and the bound."""
    import spinal_hw.estimate
    from spinal_hw.cli.options import MAX_VECTORS

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.estimate, "synthesise_design", never)
    result = invoke("estimate", "--config", valid / "net.yaml", "--artifact", valid / "art",
                    "--no-fmax", "--families", "ice40", "--vectors", 10 ** 12)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"--vectors: must be at most {MAX_VECTORS}" in result.err, result.err
    # Within the bound, vectors this machine cannot hold (a large network) are refused
    # all the same, before the synthesis.
    import quantize.latents

    monkeypatch.setattr(quantize.latents, "synthetic_latents",
                        lambda *args: np.empty(2 ** 60, dtype=np.uint8))
    result = invoke("estimate", "--config", valid / "net.yaml", "--artifact", valid / "art",
                    "--no-fmax", "--families", "ice40", "--vectors", MAX_VECTORS)
    assert result.code == 2 and "not enough memory" in result.err, result.err


# -- generate --images-only: the shell's description and its images as one ---------------
@pytest.fixture(scope="module")
def shell_design(valid, tmp_path_factory):
    """The AXI shell of the tiny network (``generate --shell axi``), to copy per test."""
    out = tmp_path_factory.mktemp("shell") / "design"
    assert invoke("generate", "--artifact", valid / "art", "--shell", "axi", "-o",
                  out).code == 0
    return out


def _shell_copy(shell_design: Path, where: Path) -> tuple[Path, dict[str, str]]:
    """A copy of the shell whose images hold markers (so a swap shows), and the markers."""
    copy = where / "design"
    shutil.copytree(shell_design, copy)
    markers = {}
    for hex_file in sorted((copy / "mem").glob("*.hex")):
        markers[f"mem/{hex_file.name}"] = f"// old {hex_file.name}\n"
        hex_file.write_text(markers[f"mem/{hex_file.name}"])
    return copy, markers


def _images(copy: Path, markers: dict[str, str]) -> list[bool]:
    """For each image: still its marker (not swapped)?"""
    return [(copy / rel).read_text() == text for rel, text in markers.items()]


@pytest.mark.parametrize("damage", [
    lambda info: info.__setitem__("shell", 5),
    lambda info: info["shell"].__setitem__("array", 3),
    lambda info: info["shell"].__setitem__("array", {"columns": 2, "colour": "red"}),
    lambda info: (info["shell"].__setitem__("topology_hash", "0" * 64),
                  info["parameters"].pop("rows")),
    lambda info: (info["shell"].__setitem__("topology_hash", "0" * 64),
                  info.__setitem__("layers", [{}] * len(info["layers"]))),
])
def test_images_only_refuses_a_damaged_shell_description(valid, shell_design, tmp_path,
                                                         damage):
    """A `<top>.json` whose shell section is not a mapping, whose array is not one of
    ArrayConfig's, or whose parameters or layers lack their keys: `generate --images-only`
    stopped with a TypeError or KeyError (exit 3). Exit 2 naming the file, nothing written."""
    copy, markers = _shell_copy(shell_design, tmp_path)
    info_path = copy / "spinal_axi.json"
    info = json.loads(info_path.read_text())
    damage(info)
    info_path.write_text(json.dumps(info))
    result = invoke("generate", "--artifact", valid / "art", "--images-only", "-o", copy)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert str(info_path) in result.err
    assert all(_images(copy, markers))


def test_images_only_that_fails_midway_replaces_no_image(valid, shell_design, tmp_path,
                                                         monkeypatch):
    """The images were replaced one by one, each atomically: a write that failed on the
    third (a full disk) left the first two new and the rest old, a design computing with
    two networks' numbers. Every image is written before any replaces its predecessor."""
    copy, markers = _shell_copy(shell_design, tmp_path)
    write_text, calls = Path.write_text, []

    def full_disk(self, *args, **kwargs):
        calls.append(self)
        if len(calls) == 3:
            raise OSError(28, "No space left on device", str(self))
        return write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_disk)
    result = invoke("generate", "--artifact", valid / "art", "--images-only", "-o", copy)
    assert result.code == 2 and "No space left on device" in result.err, result.err
    assert all(_images(copy, markers))
    assert sorted(p.name for p in (copy / "mem").iterdir()) == sorted(
        rel[4:] for rel in markers)


def test_images_only_interrupted_while_renaming_swaps_every_image(valid, shell_design,
                                                                  tmp_path, monkeypatch):
    """Ctrl-C between two renames left some images new and some old. The renames finish
    before the interruption is taken: every image new, exit 130."""
    import os
    import signal

    copy, markers = _shell_copy(shell_design, tmp_path)
    replace, calls = os.replace, []

    def interrupted(src, dst, *args, **kwargs):
        replace(src, dst, *args, **kwargs)
        calls.append(dst)
        if len(calls) == 1:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(os, "replace", interrupted)
    result = invoke("generate", "--artifact", valid / "art", "--images-only", "-o", copy)
    assert result.code == 130, result.err
    assert not any(_images(copy, markers))
    assert not [p for p in copy.rglob(".*") if "tmp" in p.name]


#: What every command that takes an artifact and a --config says of a config contradicting it.
CONTRADICTS_NUMERICS = ("numerics.input_bits is 4, but the artifact was quantised with 8; "
                        "--config sets only the array (quantise again for another numerics)")
CONTRADICTS_NETWORK = ("network.d_in is 16, but the artifact was quantised with 8; --config "
                       "sets only the array (quantise again for another network)")


@pytest.mark.parametrize("text, expected", [
    ("network:\n  d_in: 8\n", "no 'array' section, which is what --config sets for an "
                              "artifact (without one the artifact's array would be the "
                              "defaults)"),
    ("numerics:\n  input_bits: 4\narray:\n  columns: 2\n",
     CONTRADICTS_NUMERICS),
    ("network:\n  d_in: 16\narray:\n  columns: 2\n",
     CONTRADICTS_NETWORK)])
@pytest.mark.parametrize("command", [
    ["generate", "-o", "out"], ["verify", "--sim", "amaranth", "--vectors", 1],
    ["run", "--backend", "amaranth", "--latents", "x.npy", "-o", "out"]])
def test_a_config_beside_an_artifact_sets_its_array_or_is_refused(valid, tmp_path,
                                                                  monkeypatch, command, text,
                                                                  expected):
    """`generate --config num.yaml` (numerics.input_bits: 4, or a network of other widths)
    generated the artifact's 8-bit design without a word, and a config without an 'array'
    section replaced the artifact's array by the defaults. --config beside an artifact sets
    its array alone: anything it would ignore or reset is refused, before any simulation,
    nothing written."""
    import quantize.backends
    import sim.verify

    def never(*args, **kwargs):
        raise AssertionError("simulated")

    monkeypatch.setattr(sim.verify, "verify", never)
    monkeypatch.setattr(quantize.backends, "run_backend", never)
    shutil.copy(valid / "x.npy", tmp_path / "x.npy")
    (tmp_path / "c.yaml").write_text(text)
    monkeypatch.chdir(tmp_path)
    result = invoke(*command, "--artifact", valid / "art", "--config", "c.yaml")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"c.yaml: {expected}" in result.err, result.err
    assert sorted(os.listdir(tmp_path)) == ["c.yaml", "x.npy"]


@pytest.mark.parametrize("backend", ["golden", "float", "emulation"])
def test_run_a_config_a_backend_would_ignore_is_refused(valid, tmp_path, backend):
    """`run --backend golden --config c.yaml` took the config and ignored it (only a
    simulated design has an array): the same result as without it, which said nothing."""
    (tmp_path / "c.yaml").write_text("array:\n  columns: 2\n")
    result = invoke("run", "--artifact", valid / "art", "--backend", backend, "--latents",
                    valid / "x.npy", "--config", tmp_path / "c.yaml", "-o", tmp_path / "r.npz")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert (f"--config: --backend {backend} has no array to override (only amaranth, "
            "icarus, verilator, verilator-axi read one; give no --config)") in result.err
    assert sorted(os.listdir(tmp_path)) == ["c.yaml"]


def test_images_only_refuses_a_config_it_would_ignore(valid, shell_design, tmp_path):
    """`generate --images-only --config other.yaml` took the design's own array and said
    nothing of --config; refused now, exit 2, nothing written."""
    copy, markers = _shell_copy(shell_design, tmp_path)
    result = invoke("generate", "--artifact", valid / "art", "--images-only", "--config",
                    valid / "net.yaml", "-o", copy)
    assert result.code == 2 and "--config" in result.err and "--images-only" in result.err
    assert all(_images(copy, markers))


# -- outputs inside an input directory ---------------------------------------------------
COMPACT_CONFIG = ROOT / "spinal_hw" / "configs" / "compact.yaml"


@pytest.mark.parametrize("command", ["train", "policy-latents"])
def test_an_output_inside_the_dataset_replaces_none_of_it(tmp_path, monkeypatch, command):
    """`train --dataset ds -o ds/meta --force` replaced the dataset's meta/ by a training
    run, and `policy-latents --dataset ds -o ds/meta/info.json --force` its info.json by an
    array, exit 0: the input was lost. An existing path inside an input directory that is
    not the command's own output is refused, --force or not, before any work; a training
    run kept inside the dataset is still the command's own."""
    import neurovla_host.train

    def trained(*args, **kwargs):
        raise AssertionError("reached training")

    monkeypatch.setattr(neurovla_host.train, "build_policy", trained)
    ds = _sample_episode(tmp_path)
    before = snapshot(ds)
    target = ds / "meta" if command == "train" else ds / "meta" / "info.json"
    args = (["train", "--config", COMPACT_CONFIG, "--steps", 1] if command == "train"
            else ["policy-latents"])
    result = invoke(*args, "--dataset", ds, "-o", target, "--force")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"{target}: exists inside the input directory {ds}" in result.err
    assert snapshot(ds) == before
    if command == "train":
        (ds / "run").mkdir()
        (ds / "fresh").mkdir()
        (ds / "run" / "metrics.json").write_text("{}\n")
        for run in ("run", "fresh"):
            result = invoke(*args, "--dataset", ds, "-o", ds / run, "--force")
            assert result.code == 3 and "reached training" in result.err, result.err


@pytest.mark.parametrize("command", ["estimate", "explore"])
def test_an_empty_synthesis_cache_path_is_refused(valid, tmp_path, monkeypatch, command):
    """`estimate --cache ''` wrote its synthesis cache entries into the working directory
    (an empty path is "."), exit 0. Refused now, exit 2, before anything is synthesised or
    written."""
    import spinal_hw.estimate
    import spinal_hw.size

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.estimate, "synthesise_design", never)
    monkeypatch.setattr(spinal_hw.size, "confirm_by_synthesis", never)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    args = (["estimate", "--no-fmax", "--families", "ice40"] if command == "estimate" else
            ["explore", "--latency-budget-ms", 100, "--families", "ice40", "-o",
             tmp_path / "ex"])
    result = invoke(*args, "--config", valid / "net.yaml", "--cache", "")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--cache: expected a directory path, not ''" in result.err
    assert not any(work.iterdir()) and not (tmp_path / "ex").exists()


@pytest.mark.parametrize("extra", [[], ["--vector", 1]])
def test_verify_an_empty_waves_path_is_refused(valid, monkeypatch, extra):
    """`verify --waves ''` verified every vector, dumped no waveform and exited 0 (and with
    --vector said to give --waves, which was given). Refused before anything runs."""
    import sim.verify

    def never(*args, **kwargs):
        raise AssertionError("verified")

    monkeypatch.setattr(sim.verify, "verify", never)
    result = invoke("verify", "--artifact", valid / "art", "--sim", "amaranth", "--vectors",
                    2, "--waves", "", *extra)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--waves: expected a waveform path" in result.err


@pytest.mark.parametrize("option", [["--device", ""], ["--family", ""]])
@pytest.mark.parametrize("command", [
    ["size", "--latency-budget-ms", 10, "--sim", "none"],
    ["size", "--fastest", "--sim", "none"],
    ["explore", "--latency-budget-ms", 10],
])
def test_an_empty_device_or_family_is_refused_not_defaulted(valid, tmp_path, command, option):
    """`size --device ''` sized without a device and `--family ''` for xilinx7, exit 0: an
    empty value read as the option left out. Refused now, naming the empty value, nothing
    written. (`--fastest` with --device '' said "needs --device".)"""
    result = invoke(*command, "--config", valid / "net.yaml", *option, "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    expected = ("unknown device ''" if option[0] == "--device" else
                "--family '': expected one of xilinx7, ecp5, ice40")
    assert expected in result.err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("families", ["", " , "])
def test_explore_families_naming_none_is_refused(valid, tmp_path, monkeypatch, families):
    """`explore --families ''` synthesised on the sizing's family, as without --families,
    exit 0 (estimate refuses the same value). Refused now, before any synthesis."""
    import spinal_hw.size

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.size, "confirm_by_synthesis", never)
    result = invoke("explore", "--config", valid / "net.yaml", "--latency-budget-ms", 10,
                    "--families", families, "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--families: expected one or more of xilinx7, ecp5, ice40" in result.err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", [["--no-fmax"], ["--shell", "axi"]])
@pytest.mark.parametrize("device", ["LFE5U-99F", "LFE5U-25F"])
def test_estimate_a_device_it_would_not_place_on_is_refused(valid, tmp_path, monkeypatch,
                                                           option, device):
    """`estimate --no-fmax --device LFE5U-99F` (or with --shell axi, which has no place and
    route) ignored --device, even a device that does not exist, exit 0. Refused now, naming
    it, before any synthesis."""
    import spinal_hw.estimate

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.estimate, "synthesise_design", never)
    result = invoke("estimate", "--config", valid / "net.yaml", "--families", "ice40",
                    "--cache", tmp_path / "cache", "--device", device, *option)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"--device {device}: " in result.err and option[0] in result.err
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("command", [["smoothness"], ["policy-latents", "-o", "lat.npy"],
                                     ["cosim", "--backend", "golden", "-o", "co"]])
def test_an_episode_given_twice_is_refused(tmp_path, monkeypatch, command):
    """`smoothness --episodes 0,0` replayed episode 0 twice and averaged it with itself, and
    `policy-latents --episodes 0,0` sampled its calibration from both copies, exit 0, where
    cosim refused the list. Every command that takes --episodes refuses it now, before the
    policy is loaded."""
    import neurovla_host.policy

    def never(*args, **kwargs):
        raise AssertionError("loaded the policy")

    monkeypatch.setattr(neurovla_host.policy, "load_policy", never)
    monkeypatch.chdir(tmp_path)
    ds = _sample_episode(tmp_path)
    result = invoke(*command, "--dataset", ds, "--episodes", "0,0")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--episodes: episode 0 is given twice" in result.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.parametrize("command", [["explore", "--latency-budget-ms", 10, "--config"],
                                     ["cosim", "--backend", "golden", "--config"]])
@pytest.mark.parametrize("text", ["", " "])
def test_a_blank_scheduler_is_refused(valid, tmp_path, monkeypatch, command, text):
    """`explore --scheduler ''` (or cosim's) ran on dask-local, as without the option but
    ignoring $SPINAL_HW_SCHEDULER, exit 0. Refused by the parser now, exit 2."""
    monkeypatch.setenv("SPINAL_HW_SCHEDULER", "local")
    config = valid / "net.yaml" if command[0] == "explore" else COMPACT_CONFIG
    result = invoke(*command, config, "--scheduler", text, "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "argument --scheduler: expected local, dask-local or tcp://HOST:PORT" in result.err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [
    ["latents", "-o", "out"],
    ["quantize", "ckpt.pt", "-o", "out"],
    ["run", "--artifact", "art", "--backend", "golden", "--latents", "x.npy", "-o", "out"],
    ["generate", "--artifact", "art", "-o", "out"],
    ["verify", "--artifact", "art", "--sim", "amaranth", "--vectors", 1],
])
def test_an_empty_config_is_named_as_the_option(valid, tmp_path_factory, monkeypatch,
                                                command):
    """`--config ''` was the working directory: latents and quantize said ".: cannot read
    config (Is a directory)", and run, generate and verify used the artifact's array as
    without --config, exit 0. Refused now, naming --config, nothing written."""
    import sim.verify

    def never(*args, **kwargs):
        raise AssertionError("verified")

    monkeypatch.setattr(sim.verify, "verify", never)
    d = _fresh(tmp_path_factory, valid, "cfg-empty")
    monkeypatch.chdir(d)
    before = snapshot(d)
    result = invoke(*command, "--config", "")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--config: expected a YAML file or a shipped config's name, not ''" in result.err
    assert snapshot(d) == before


@pytest.mark.parametrize("args, option", [
    (["size", "--config", "net.yaml", "--latency-budget-ms", 10, "--sim", "none", "-o", "out",
      "--activity", ""], "--activity"),
    (["size", "--config", "net.yaml", "--latency-budget-ms", 10, "--sim", "none", "-o", "out",
      "--artifact", ""], "--artifact"),
    (["estimate", "--config", "net.yaml", "--no-fmax", "--families", "ice40", "--artifact",
      ""], "--artifact"),
    (["cosim", "--backend", "golden", "-o", "out", "--artifact", ""], "--artifact"),
    (["cosim", "--backend", "golden", "-o", "out", "--policy", ""], "--policy"),
    (["smoothness", "--dataset", ""], "--dataset"),
    (["smoothness", "--mapping", ""], "--mapping"),
    (["train", "--config", "net.yaml", "-o", "out", "--dataset", ""], "--dataset"),
    (["quantize", "ckpt.pt", "-o", "out", "--calib", ""], "--calib"),
    (["quantize", "", "-o", "out"], "checkpoint"),
    (["run", "--artifact", "art", "--backend", "golden", "-o", "out", "--latents", ""],
     "--latents"),
    (["generate", "-o", "out", "--artifact", ""], "--artifact"),
    (["compare", "", "x.npy"], "a"),
    (["lockstep", "art", ""], "second"),
])
def test_an_empty_input_path_is_refused_by_the_parser(valid, tmp_path_factory, monkeypatch,
                                                      args, option):
    """An empty input path was the working directory or read as the option left out:
    `size --activity ''` sized for the worst case and `cosim --artifact ''` quantised anew,
    exit 0; `size --artifact ''` said its output was inside "the artifact ,", `--mapping ''`
    named ".". Each is refused by the parser now, exit 2, naming the option."""
    d = _fresh(tmp_path_factory, valid, "empty-path")
    monkeypatch.chdir(d)
    before = snapshot(d)
    result = invoke(*args)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"argument {option}: expected a path, not ''" in result.err
    assert snapshot(d) == before


# -- cosim: the raster step and the dataset's own directory ------------------------------
def _never_calibrated(monkeypatch) -> None:
    import neurovla_host.cosim

    def never(*args, **kwargs):
        raise AssertionError("calibrated")

    monkeypatch.setattr(neurovla_host.cosim, "calibrate", never)


def test_a_raster_step_past_the_run_is_refused_before_it(tmp_path, monkeypatch):
    """`cosim --max-steps 2 --raster-step 2` drew step 1's raster (the last), exit 0, as if
    it were the one asked for. Refused now, exit 2, naming the option and the steps' range,
    before the calibration and the run, nothing written; the last step is drawn when asked
    for."""
    import neurovla_host.cosim

    ds = _sample_episode(tmp_path)
    with monkeypatch.context() as m:
        _never_calibrated(m)
        result = invoke("cosim", "--dataset", ds, "--backend", "golden", "--max-steps", 2,
                        "--raster-step", 2, "-o", tmp_path / "co")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--raster-step" in result.err and "in [0, 1] for the 2 steps" in result.err
    assert not (tmp_path / "co").exists()
    drawn = []
    plot = neurovla_host.cosim.plot_cosim

    def recording(out, rows, traces, names, golden=None, raster=None):
        drawn.append(raster[1])
        return plot(out, rows, traces, names, golden, raster)

    monkeypatch.setattr(neurovla_host.cosim, "plot_cosim", recording)
    result = invoke("cosim", "--dataset", ds, "--backend", "golden", "--max-steps", 2,
                    "--raster-step", 1, "-o", tmp_path / "co")
    assert result.code == 0, result.err
    assert drawn == [1] and (tmp_path / "co" / "raster.png").is_file()


def test_a_cosim_output_in_the_dataset_replaces_none_of_it(episode, tmp_path, monkeypatch):
    """`cosim --dataset ds -o ds --force` wrote its artifact, steps.csv and report among the
    dataset's files (and `-o ds/meta --force` would have replaced meta/), exit 0; so did
    `-o ART --artifact ART --force` into the artifact, whose manifest then lists too few
    files. Refused now, --force or not, as train and policy-latents refuse it (fsutil's
    inputs), before the calibration; a new directory inside the dataset is still written,
    and so is the output whose artifact/ a rerun reuses."""
    _never_calibrated(monkeypatch)
    ds, artifact = episode
    policy = tmp_path / "policies" / "compact.pt"
    policy.parent.mkdir()
    shutil.copy(ROOT / "spinal_hw" / "policies" / "compact.pt", policy)
    before = snapshot(ds.parent)
    cases = [(ds, [], "is or holds the input"),
             (ds / "meta", [], "exists inside the input directory"),
             (ds / "data", [], "exists inside the input directory"),
             (artifact, ["--artifact", artifact], "is the artifact"),
             (policy.parent, ["--policy", policy], "is or holds the input")]
    for out, extra, expected in cases:
        result = invoke("cosim", "--dataset", ds, "--backend", "golden", "--max-steps", 1,
                        *extra, "-o", out, "--force")
        assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
        assert f"{out}: {expected}" in result.err, result.err
    assert snapshot(ds.parent) == before
    result = invoke("cosim", "--dataset", ds, "--backend", "golden", "--max-steps", 1,
                    "--artifact", artifact, "-o", ds / "fresh", "--force")
    assert result.code == 0, result.err
    assert (ds / "fresh" / "summary.json").is_file()
    shutil.rmtree(ds / "fresh")
    assert snapshot(ds.parent) == before
    result = invoke("cosim", "--dataset", ds, "--backend", "golden", "--max-steps", 1,
                    "--artifact", artifact, "-o", artifact.parent)
    assert result.code == 0, result.err
    assert snapshot(artifact) == {k[len("first/artifact/"):]: v for k, v in before.items()
                                  if k.startswith("first/artifact/")}


# -- size/explore: --family and the array overrides ---------------------------------------
@pytest.mark.parametrize("command", [["size", "--sim", "none"], ["explore"]])
@pytest.mark.parametrize("family", ["", "xilinx", "ECP5"])
def test_a_family_that_is_none_is_named_as_the_option(valid, tmp_path, command, family):
    """`size --family ''` (or any unknown family) said "calibration.json: no coefficients
    for family ''", naming a file the user never gave, and explore "unknown device family".
    Refused now, naming --family and the known families, nothing written."""
    result = invoke(*command, "--config", valid / "net.yaml", "--latency-budget-ms", 10,
                    "--family", family, "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"--family {family!r}: expected one of xilinx7, ecp5, ice40" in result.err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [["size", "--sim", "none"], ["explore"]])
@pytest.mark.parametrize("option, value, rule", [
    ("--external-bus-bits", "5000", "array.external_bus_bits must be in [1, 4096], not 5000"),
    ("--clock-mhz", "0", "array.clock_mhz must be a number in [0.001, 1000]"),
    ("--clock-mhz", "nan", "array.clock_mhz must be a number in [0.001, 1000]"),
    ("--clock-mhz", "inf", "array.clock_mhz must be a number in [0.001, 1000]"),
])
def test_an_array_override_out_of_range_names_the_option(valid, tmp_path, command, option,
                                                         value, rule):
    """`size --external-bus-bits 5000` (or `--clock-mhz 0`) said "array.external_bus_bits
    must be in [1, 4096]", the config's key, which the config file did not set. The option
    goes through the config field's own rule, and the refusal names the option."""
    result = invoke(*command, "--config", valid / "net.yaml", "--latency-budget-ms", 10,
                    option, value, "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"{option} {value}: {rule}" in result.err, result.err
    assert not (tmp_path / "out").exists()


def test_an_external_bus_the_core_takes_is_the_configs_rule(valid, tmp_path):
    """A 3-bit external bus is a bus the bare core streams (the config's rule, [1, 4096]:
    a row takes ceil(row bits / 3) beats); the option and the config key accept the same
    widths, and the sweep's designs carry it."""
    cfg = tmp_path / "bus3.yaml"
    cfg.write_text((valid / "net.yaml").read_text() + "array:\n  external_bus_bits: 3\n")
    sweeps = {}
    for name, config, extra in (("option", valid / "net.yaml", ["--external-bus-bits", 3]),
                                ("config", cfg, [])):
        result = invoke("size", "--config", config, "--latency-budget-ms", 100, "--weights",
                        "external", "--sim", "none", *extra, "-o", tmp_path / name)
        assert result.code == 0, result.err
        sweeps[name] = json.loads((tmp_path / name / "size.json").read_text())["points"]
    assert {p["array"]["external_bus_bits"] for p in sweeps["option"]} == {3}
    assert [p["cycles"] for p in sweeps["option"]] == [p["cycles"] for p in sweeps["config"]]


# -- a fresh probe: options named, given twice, ignored; caches in another artifact ------
@pytest.mark.parametrize("family", ["", "foo"])
def test_verify_a_family_that_is_none_is_refused_before_simulating(valid, monkeypatch, family):
    """`verify --family foo` simulated every vector, then said "configs/energy/foo.yaml: no
    energy coefficients", naming a file the user never gave. Refused now, naming --family,
    before the artifact is simulated."""
    import sim.verify

    def never(*args, **kwargs):
        raise AssertionError("verified")

    monkeypatch.setattr(sim.verify, "verify", never)
    result = invoke("verify", "--artifact", valid / "art", "--sim", "amaranth", "--vectors", 2,
                    "--family", family)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"--family {family!r}: expected one of xilinx7, ecp5, ice40" in result.err


@pytest.mark.parametrize("options, message", [
    (["--columns", 5000], "--columns 5000: array.columns must be in [1, 4096], not 5000"),
    (["--columns", 8, "--neuron-share", 3],
     "--columns 8 --neuron-share 3: array.neuron_share must divide array.columns (8), not 3"),
])
def test_estimate_an_array_override_out_of_range_names_the_options(valid, tmp_path, monkeypatch,
                                                                  options, message):
    """`estimate --columns 5000` said "array.columns must be in [1, 4096]", the key of a
    config that did not set it. The refusal names the options, before any synthesis."""
    import spinal_hw.estimate

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.estimate, "synthesise_design", never)
    result = invoke("estimate", "--config", valid / "net.yaml", "--no-fmax", "--families",
                    "ice40", "--cache", tmp_path / "cache", *options)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert message in result.err, result.err
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("command", [["estimate", "--no-fmax"],
                                     ["explore", "--latency-budget-ms", 10, "-o", "out"]])
def test_a_family_given_twice_is_refused(valid, tmp_path, monkeypatch, command):
    """`explore --families ice40,ice40` synthesised every candidate twice on ice40 and listed
    both (estimate too), exit 0. Refused now, as --seeds and --episodes refuse theirs."""
    import spinal_hw.estimate
    import spinal_hw.size

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.estimate, "synthesise_design", never)
    monkeypatch.setattr(spinal_hw.size, "confirm_by_synthesis", never)
    monkeypatch.chdir(tmp_path)
    result = invoke(*command, "--config", valid / "net.yaml", "--families", "ice40, ecp5,ice40",
                    "--cache", tmp_path / "cache")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--families: ice40 is given twice" in result.err
    assert not (tmp_path / "cache").exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize("families", ["foo", "ice40,ECP5"])
@pytest.mark.parametrize("command", [["estimate", "--no-fmax"],
                                     ["explore", "--latency-budget-ms", 10, "-o", "out"]])
def test_an_unknown_family_names_the_option(valid, tmp_path, monkeypatch, command, families):
    """`explore --families foo` said "unknown device family 'foo'", naming no option (verify
    --family names its own). Now '--families: unknown device family ...', exit 2, before
    any synthesis."""
    import spinal_hw.estimate
    import spinal_hw.size

    def never(*args, **kwargs):
        raise AssertionError("synthesised")

    monkeypatch.setattr(spinal_hw.estimate, "synthesise_design", never)
    monkeypatch.setattr(spinal_hw.size, "confirm_by_synthesis", never)
    monkeypatch.chdir(tmp_path)
    result = invoke(*command, "--config", valid / "net.yaml", "--families", families,
                    "--cache", tmp_path / "cache")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    bad = families.split(",")[-1]
    assert (f"--families: unknown device family '{bad}' (expected one or more of xilinx7, "
            "ecp5, ice40, comma-separated)") in result.err, result.err
    assert not (tmp_path / "cache").exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize("command, option, value, expected", [
    (["size", "--sim", "none", "--latency-budget-ms", 10, "-o", "out"], "--spike-rate", "0",
     "must be in (0, 1], not 0"),
    (["explore", "--latency-budget-ms", 10, "-o", "out"], "--spike-rate", "-0",
     "must be in (0, 1], not -0"),
    (["size", "--sim", "none", "--latency-budget-ms", 10, "-o", "out"], "--spike-rate", "1.5",
     "must be in (0, 1], not 1.5"),
    (["lockstep", "a", "b"], "--reset-every", "0",
     "expected a power of two of at least 2, not '0'"),
    (["lockstep", "a", "b"], "--reset-every", "-4",
     "expected a power of two of at least 2, not '-4'")])
def test_an_option_bound_says_what_is_taken(valid, tmp_path, monkeypatch, command, option,
                                            value, expected):
    """`size --spike-rate 1.5` said "must be in [0, 1]" and `--spike-rate 0` then "must be in
    (0, 1]"; `lockstep --reset-every 0` said "must be >= 1", and 1 is refused as no power of
    two of at least 2. Each bound is now the one the option takes, from the parser."""
    monkeypatch.chdir(tmp_path)
    if command[0] != "lockstep":
        command = [*command, "--config", valid / "net.yaml"]
    result = invoke(*command, option, value)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"argument {option}: {expected}" in result.err, result.err
    assert not os.listdir(tmp_path)


def test_a_dataflow_given_twice_is_searched_once(valid, tmp_path):
    """`size --dataflow broadcast,broadcast` evaluated, listed and drew every broadcast
    shape twice (44 points, each twice, where --pe and --neuron-share already kept one of
    each). The search axis holds each value once."""
    points = {}
    for name, dataflow in (("twice", "broadcast,broadcast"), ("once", "broadcast")):
        result = invoke("size", "--config", valid / "net.yaml", "--latency-budget-ms", 10,
                        "--sim", "none", "--dataflow", dataflow, "--pe", "multiply,multiply",
                        "--neuron-share", "2,1,2", "-o", tmp_path / name)
        assert result.code == 0, result.err
        points[name] = json.loads((tmp_path / name / "size.json").read_text())["points"]
    assert points["twice"] == points["once"]
    shapes = [json.dumps(p["array"], sort_keys=True) for p in points["twice"]]
    assert len(shapes) == len(set(shapes))


def test_explore_seeds_without_a_place_and_route_device_are_refused(valid, tmp_path):
    """`explore --seeds 1` without --fmax-device ignored the seeds without a word (nothing
    is placed and routed), exit 0. Refused now, as estimate refuses --device with
    --no-fmax."""
    result = invoke("explore", "--config", valid / "net.yaml", "--latency-budget-ms", 10,
                    "--seeds", "1,5", "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "--seeds 1,5: placement seeds of --fmax-device, which is not given" in result.err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["", "sub/cache"])
def test_a_synthesis_cache_in_another_artifact_is_refused(valid, tmp_path_factory, where):
    """`estimate --cache art` without --artifact wrote its synthesis entries into that
    artifact directory, exit 0, and every later command refused the artifact (files its
    manifest does not list). Refused now for any artifact directory, read or not."""
    d = _fresh(tmp_path_factory, valid, "cache-art")
    before = snapshot(d)
    cache = d / "art" / where if where else d / "art"
    result = invoke("estimate", "--config", d / "net.yaml", "--no-fmax", "--families",
                    "ice40", "--cache", cache)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"is or lies inside the artifact {(d / 'art').resolve()}, whose manifest" \
        in result.err
    assert snapshot(d) == before


@pytest.mark.parametrize("command", [["size", "--sim", "none", "--latency-budget-ms", 10],
                                     ["size", "--sim", "none", "--fastest", "--device",
                                      "xc7a35t"],
                                     ["explore", "--latency-budget-ms", 10]])
def test_a_neuron_share_past_max_columns_is_refused(valid, tmp_path, command):
    """`size --max-columns 1 --neuron-share 8` swept no shape and ended in "internal error:
    ValueError: min() arg is an empty sequence", exit 3. Refused now, exit 2, naming both
    options; a share that leaves some shape is still searched alone."""
    result = invoke(*command, "--config", valid / "net.yaml", "--max-columns", 1,
                    "--neuron-share", "8,4", "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert ("--max-columns 1: no array shape to search, as every --neuron-share (4,8) rounds"
            in result.err)
    assert "give --max-columns >= 4" in result.err and not (tmp_path / "out").exists()
    result = invoke("size", "--sim", "none", "--latency-budget-ms", 10, "--config",
                    valid / "net.yaml", "--max-columns", 1, "--neuron-share", "1,8", "-o",
                    tmp_path / "out")
    assert result.code == 0, result.err


@pytest.mark.parametrize("where", ["absent/sub/w.vcd", "x.npy/w.vcd", "/proc/w.vcd"])
def test_verify_waves_where_no_file_can_be_written_is_refused_first(valid, tmp_path_factory,
                                                                   monkeypatch, where):
    """`verify --sim verilator --waves /proc/w.vcd` simulated, then ended in "internal
    error: RuntimeError: the verilator simulation wrote no waveform", exit 3; with amaranth,
    or a folder that does not exist, it named the hidden sibling (.w.vcd.tmp-PID.vcd) and
    printed two RuntimeWarning lines. Refused now, before the simulation, naming --waves
    and the folder; nothing is left there."""
    import sim.verify

    def never(*args, **kwargs):
        raise AssertionError("verified")

    monkeypatch.setattr(sim.verify, "verify", never)
    d = _fresh(tmp_path_factory, valid, "waves")
    monkeypatch.chdir(d)
    before = snapshot(d)
    result = invoke("verify", "--artifact", "art", "--sim", "verilator", "--vectors", 1,
                    "--waves", where)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    folder = Path(where).parent if where.startswith("/") else d / Path(where).parent
    assert f"--waves: {where}: cannot write a file in {folder} (" in result.err, result.err
    assert snapshot(d) == before and not (d / "absent").exists()
    # A folder that takes files is left as it was: the probe file is removed.
    monkeypatch.setattr(sim.verify, "verify", lambda *a, **k: {"bit_exact": True,
                                                               "cycle_model_exact": True})
    assert invoke("verify", "--artifact", "art", "--sim", "verilator", "--vectors", 1,
                  "--waves", "w.vcd").code == 0
    assert snapshot(d) == before


def test_a_network_past_memory_is_bad_input_not_a_bug(valid, tmp_path, monkeypatch):
    """`init` of a config whose network does not fit in memory (network.hidden: 100000, a
    40 GB weight) ended in "internal error: RuntimeError: [enforce fail at alloc_cpu.cpp]",
    exit 3: torch's CPU allocator raises a RuntimeError, not a MemoryError. It is the
    user's input, exit 2, as a MemoryError is; another RuntimeError is still a bug."""
    import quantize.spinal

    def huge(*args, **kwargs):
        return torch.empty(2 ** 45)        # 128 TiB: no machine allocates it

    monkeypatch.setattr(quantize.spinal, "build_model", huge)
    result = invoke("init", "--config", valid / "net.yaml", "-o", tmp_path / "c.pt")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert ("not enough memory for this input (you tried to allocate 140737488355328 bytes)"
            in result.err)
    assert not (tmp_path / "c.pt").exists()

    def broken(*args, **kwargs):
        raise RuntimeError("some other failure")

    monkeypatch.setattr(quantize.spinal, "build_model", broken)
    result = invoke("init", "--config", valid / "net.yaml", "-o", tmp_path / "c.pt")
    assert result.code == 3 and "internal error: RuntimeError: some other failure" in result.err


# -- outputs inside an artifact directory that is no input -------------------------------
def test_an_output_inside_any_artifact_is_refused(valid, tmp_path_factory, monkeypatch):
    """`latents -o art/new.npy`, `policy-latents -o art/l.npy` and `cosim -o LINK --force`
    (LINK a link to an artifact) wrote into an artifact directory that was none of their
    inputs, exit 0, and every later load refused the artifact (a file its manifest does not
    list) until the file was removed. Every writer refuses an output inside an artifact
    directory, or that is one and not what it writes, --force or not, before the work,
    exit 2, naming the path and the artifact; quantize still rewrites its artifact, and a
    path beside it is still written."""
    import neurovla_host.cosim

    def never(*args, **kwargs):
        raise AssertionError("calibrated")

    monkeypatch.setattr(neurovla_host.cosim, "calibrate", never)
    d = _fresh(tmp_path_factory, valid, "in-art")
    monkeypatch.chdir(d)
    (d / "link").symlink_to("art")
    before = snapshot(d / "art")
    inside = "is inside the artifact directory"
    cases = [(["latents", "--config", "net.yaml", "-n", 3, "-o", "art/new.npy"], inside),
             (["latents", "--config", "net.yaml", "-n", 3, "-o", "link/new.npy", "--force"],
              inside),
             (["latents", "--config", "net.yaml", "-n", 3, "-o", "art/arrays/n.npy"], inside),
             (["init", "--config", "net.yaml", "-o", "art/c.pt"], inside),
             (["run", "--artifact", "art", "--backend", "golden", "--latents", "x.npy", "-o",
               "link/r.npz"], inside),
             (["quantize", "ckpt.pt", "--config", "net.yaml", "-o", "art/sub"], inside),
             (["size", "--config", "net.yaml", "--sim", "none", "--latency-budget-ms", 10,
               "-o", "art/s"], inside),
             (["policy-latents", "--episodes", 0, "-o", "art/l.npy"], inside),
             (["cosim", "--episodes", 0, "--backend", "golden", "--max-steps", 1, "-o",
               "link", "--force"], "is the artifact directory"),
             (["cosim", "--episodes", 0, "--backend", "golden", "--max-steps", 1, "-o",
               "art/co"], inside)]
    for args, expected in cases:
        result = invoke(*args)
        assert result.code == 2 and len(result.err.splitlines()) == 1, (args, result.err)
        out = args[args.index("-o") + 1]
        assert f"{out}" in result.err and expected in result.err, (args, result.err)
        assert str((d / "art").resolve()) in result.err, result.err
        assert snapshot(d / "art") == before, args
    assert invoke("run", "--artifact", "art", "--backend", "golden", "--latents", "x.npy",
                  "-o", "r.npz").code == 0
    assert invoke("quantize", "ckpt.pt", "--config", "net.yaml", "-o", "link").code == 0
    assert (d / "link").is_symlink() and invoke("run", "--artifact", "art", "--backend",
                                                "golden", "--latents", "x.npy", "-o",
                                                "r2.npz").code == 0


@pytest.mark.parametrize("command", [["smoothness"], ["policy-latents", "-o", "lat.npy"],
                                     ["cosim", "--backend", "golden", "-o", "co"]])
@pytest.mark.parametrize("text", [" ", ",", "", "1;2"])
def test_episodes_naming_no_integer_say_what_is_expected(tmp_path, monkeypatch, command,
                                                         text):
    """`cosim --episodes ' '` (or ',', or '') said "episode ' ' is not in ds", as if a
    missing episode were named. Every command that takes --episodes says now that it
    expects comma-separated integers, before the policy is loaded, nothing written."""
    import neurovla_host.policy

    def never(*args, **kwargs):
        raise AssertionError("loaded the policy")

    monkeypatch.setattr(neurovla_host.policy, "load_policy", never)
    monkeypatch.chdir(tmp_path)
    ds = _sample_episode(tmp_path)
    result = invoke(*command, "--dataset", ds, "--episodes", text)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"--episodes must be comma-separated integers, not {text!r}" in result.err
    assert "is not in" not in result.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.parametrize("kind", ["pickle", "legacy-torch", "text", "zip-torch"])
def test_a_file_that_is_no_array_is_named_never_unpickled(valid, tmp_path, kind):
    """`size --activity bad.pt` (a pickle, an old torch checkpoint, any text) passed on
    numpy's "you can load it unsafely using the `allow_pickle=` keyword argument", and a
    zip torch checkpoint was called an .npz archive. Every reader of latents (size and
    explore --activity, run --latents, quantize --calib) and of run results (compare)
    names the file and what it expects, never the unpickling, exit 2, nothing written."""
    import pickle

    bad = tmp_path / "bad.pt"
    if kind == "pickle":
        bad.write_bytes(pickle.dumps({"a": 1}))
    elif kind == "text":
        bad.write_text("hello\n")
    else:
        torch.save({"a": torch.zeros(2)}, bad,
                   _use_new_zipfile_serialization=kind == "zip-torch")
    expected = ("a zip archive (an .npz, a torch checkpoint), expected a .npy array of "
                "latents [N, 2, 8]" if kind == "zip-torch" else
                "not a .npy file (no .npy header), expected a .npy array of latents [N, 2, 8]")
    runs = [["size", "--config", valid / "net.yaml", "--sim", "none", "--latency-budget-ms",
             10, "--activity", bad, "-o", tmp_path / "s"],
            ["explore", "--config", valid / "net.yaml", "--latency-budget-ms", 10,
             "--activity", bad, "-o", tmp_path / "s"],
            ["run", "--artifact", valid / "art", "--backend", "golden", "--latents", bad,
             "-o", tmp_path / "r.npz"],
            ["quantize", valid / "ckpt.pt", "--config", valid / "net.yaml", "--calib", bad,
             "-o", tmp_path / "a"]]
    for args in runs:
        result = invoke(*args)
        assert result.code == 2 and len(result.err.splitlines()) == 1, (args, result.err)
        assert f"{bad}: {expected}" in result.err, result.err
        assert "pickle" not in result.err, result.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.pt"]
    result = invoke("compare", bad, bad)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert "pickle" not in result.err and f"{bad}: " in result.err, result.err
    if kind != "zip-torch":
        assert "not an .npz run result of `spinal-hw run` (no .npz header)" in result.err


@pytest.mark.parametrize("kind, expected", [
    ("object-member", "array 'actions_int' holds Python objects (never unpickled), not a run "
                      "result's numbers"),
    ("object-npy", "a plain array, not an .npz run result of `spinal-hw run`"),
    ("raw-member", "missing array 'actions_int' (not a spinal-hw run result)")])
def test_a_result_of_objects_is_named_never_unpickled(valid, tmp_path, kind, expected):
    """`compare r.npz bad.npz`, bad.npz holding an object array, passed on numpy's "Object
    arrays cannot be loaded when allow_pickle=False", an option this tool does not have; an
    object .npy the same, and a zip member that is no .npy (np.load gives its bytes) ended
    in exit 3. Each is named from its header, unread: exit 2, one line."""
    import zipfile

    good = tmp_path / "r.npz"
    assert invoke("run", "--artifact", valid / "art", "--backend", "golden", "--latents",
                  valid / "x.npy", "-o", good).code == 0
    arrays = dict(np.load(good))
    bad = tmp_path / "bad.npz"
    if kind == "object-member":
        np.savez(bad, **{**arrays, "actions_int": np.array([1, "a"], dtype=object)})
    elif kind == "object-npy":
        with open(bad, "wb") as f:
            np.save(f, np.array([1, "a"], dtype=object))
    else:
        with zipfile.ZipFile(bad, "w") as z:
            for key in ("actions_int", "spike_counts", "actions"):
                z.writestr(key, "not an array")
    for a, b in ((good, bad), (bad, good)):
        result = invoke("compare", a, b)
        assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
        assert f"{bad}: {expected}" in result.err, result.err
        assert "allow_pickle" not in result.err
    assert invoke("compare", good, good).code == 0


def _alias_bomb(levels: int) -> str:
    """A network.d_in of ``levels`` nested lists of ten aliases each: 10**levels values."""
    items = ["&a0 [x, x, x, x, x, x, x, x, x, x]"]
    items += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, levels + 1)]
    return "network:\n  d_in: [" + ", ".join(items) + "]\n"


@pytest.mark.parametrize("kind, expected", [
    ("bomb", "config holds more than 10000 values with its aliases expanded"),
    ("recursive", "config refers to itself (an alias inside its own anchor)"),
    ("huge", "larger than 1 MiB, not a config (a YAML file)")])
@pytest.mark.parametrize("command", [
    ["latents", "-n", 1, "-o", "x.npy", "--config"],
    ["smoothness", "--dataset", SAMPLE, "--mapping"]])
def test_a_yaml_input_past_its_size_is_refused_unread(tmp_path, monkeypatch, command, kind,
                                                      expected):
    """`--config /dev/zero` read until the OOM killer ended it (22 GB), and a 300-byte
    config of nine nested lists of ten aliases each is 10**9 values, which the error's repr
    built in full (six levels: 1 GB and a line of megabytes). A YAML input (config,
    mapping) is read to 1 MiB and its aliases counted, not expanded: exit 2, one short
    line naming the file; anchors and merges as such still load."""
    bad = tmp_path / "bad.yaml"
    if kind == "bomb":
        bad.write_text(_alias_bomb(5))
    elif kind == "recursive":
        bad.write_text("network: &n\n  d_in: *n\n")
    else:
        bad.write_bytes(b"#" * (1 << 20) + b"\n")
    monkeypatch.chdir(tmp_path)
    result = invoke(*command, bad)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err[:300]
    what = "mapping" if command[0] == "smoothness" else "config"
    assert f"{bad}: {expected.replace('config', what)}" in result.err, result.err[:300]
    assert len(result.err) < 300, result.err[:300]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]
    (tmp_path / "ok.yaml").write_text("numerics: &n {input_bits: 8}\narray:\n  columns: 8\n"
                                      "network: {d_in: 8, timesteps: 2}\n")
    assert invoke("latents", "-n", 1, "-o", "x.npy", "--config", "ok.yaml").code == 0


@pytest.mark.parametrize("command", [
    ["verify", "--sim", "amaranth", "--artifact", "art", "--vectors"],
    ["size", "--config", "net.yaml", "--artifact", "art", "--sim", "amaranth",
     "--latency-budget-ms", 10, "-o", "s10", "--confirm-vectors"],
    ["estimate", "--config", "net.yaml", "--artifact", "art", "--no-fmax", "--families",
     "ice40", "--vectors"]])
def test_vector_counts_past_the_bound_are_refused_first(valid, monkeypatch, command):
    """`size --sim amaranth --confirm-vectors 100000000` was killed by the kernel's OOM
    killer: every vector is drawn, run through the golden model and simulated at once
    (about 50 KiB each at the peak on the compact network, 18 ms each on Verilator). A
    count past MAX_VECTORS is refused by the parser, exit 2, naming the option and the
    bound, before anything runs or is written; the bound itself is taken."""
    import sim.verify
    import spinal_hw.estimate
    from spinal_hw.cli.options import MAX_VECTORS

    taken = []

    def counted(*args, **kwargs):
        taken.append(kwargs.get("vectors", args[3] if len(args) > 3 else None))
        raise AssertionError("ran")

    monkeypatch.setattr(sim.verify, "verify", counted)
    monkeypatch.setattr(sim.verify, "confirm_cycles", counted)
    monkeypatch.setattr(spinal_hw.estimate, "estimate", counted)
    monkeypatch.chdir(valid)
    for count in (10 ** 8, MAX_VECTORS + 1):
        result = invoke(*command, count)
        assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
        assert (f"argument {command[-1]}: must be at most {MAX_VECTORS} (the vectors are "
                f"drawn and simulated in memory, at once), not {count}") in result.err
    assert not taken and not (valid / "s10").exists()
    result = invoke(*command, MAX_VECTORS)
    assert result.code == 3 and "AssertionError: ran" in result.err, result.err
    assert not (valid / "s10").exists()


def test_a_latent_count_past_the_bound_is_refused_first(tmp_path_factory, valid):
    """`latents -n 100000000` drew 100 GB of float32 at once, and the OOM killer ended it
    unannounced. Refused by the parser now, exit 2, naming -n and the bound; nothing is
    written."""
    from spinal_hw.cli.options import MAX_VECTORS

    d = _fresh(tmp_path_factory, valid, "latents-n")
    before = snapshot(d)
    for count in (10 ** 8, MAX_VECTORS + 1):
        result = invoke("latents", "--config", d / "net.yaml", "-n", count, "-o", d / "l.npy")
        assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
        assert (f"argument -n: must be at most {MAX_VECTORS} (the sequences are drawn in "
                f"memory, at once), not {count}") in result.err
    assert snapshot(d) == before
    assert invoke("latents", "--config", d / "net.yaml", "-n", 3, "-o", d / "l.npy").code == 0


@pytest.mark.parametrize("where", ["/proc/x.npz", "/sys/x", "/proc/1/absent/x.npz",
                                   "x.npy/sub/out"])
def test_an_output_where_nothing_can_be_written_is_refused_before_the_work(
        valid, tmp_path_factory, monkeypatch, where):
    """`run -o /proc/x.npz` (or `-o /sys/x`, or below a file) ran the whole simulation and
    was refused only at the final write. The output checks make and remove a probe file in
    the nearest existing folder above the output first: exit 2 naming the output, before
    the work, nothing left behind; an output in a folder still to be made is written."""
    import quantize.backends
    import spinal_hw.size

    def never(*args, **kwargs):
        raise AssertionError("worked")

    monkeypatch.setattr(quantize.backends, "run_backend", never)
    monkeypatch.setattr(spinal_hw.size, "search", never)
    d = _fresh(tmp_path_factory, valid, "nowhere")
    monkeypatch.chdir(d)
    before = snapshot(d)
    runs = [["run", "--artifact", "art", "--backend", "golden", "--latents", "x.npy"],
            ["size", "--config", "net.yaml", "--sim", "none", "--latency-budget-ms", 10],
            ["latents", "--config", "net.yaml", "-n", 3],
            ["init", "--config", "net.yaml"],
            ["quantize", "ckpt.pt", "--config", "net.yaml"]]
    for args in runs:
        result = invoke(*args, "-o", where)
        assert result.code == 2 and len(result.err.splitlines()) == 1, (args, result.err)
        assert f"{where}: cannot write here (" in result.err, (args, result.err)
        assert snapshot(d) == before, args
    monkeypatch.undo()
    monkeypatch.chdir(d)
    assert invoke(*runs[2], "-o", "new/deep/x.npy").code == 0
    assert sorted(p.name for p in (d / "new" / "deep").iterdir()) == ["x.npy"]


def _cli_process(*args, cwd: Path, timeout: float = 60):
    """``spinal-hw ARGS`` in a child process, killed after ``timeout`` s: a regression that
    waits on a FIFO forever fails the test (subprocess.TimeoutExpired), never hangs it."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "spinal_hw.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def _fifo_input(valid: Path, d: Path, kind: str) -> tuple[list, str]:
    """Input ``kind`` as a FIFO in ``d`` (``d/f``, or a file of a copied artifact or
    dataset): the command that reads it and the refusal expected (its file named first)."""
    os.mkfifo(d / "f")
    inside = {"manifest": ("art", valid / "art", "manifest.json"),
              "meta": ("ds", SAMPLE, "meta/info.json"),
              "parquet": ("ds", SAMPLE, "data/chunk-000/episode_000000.parquet")}
    if kind in inside:
        name, source, rel = inside[kind]
        shutil.copytree(source, d / name)
        (d / name / rel).unlink()
        os.mkfifo(d / name / rel)
    no_writer = ("a pipe that nothing was written to in 2 s and no process has open for "
                 "writing; expected a file, or a pipe a process writes, as <(...) gives")
    seeked = ("f: a pipe (FIFO), expected a regular file (it is read by seeking in it, not "
              "as a stream)")
    return {
        "config": (["latents", "-n", 1, "-o", "x.npy", "--config", "f"],
                   f"f: cannot read config ({no_writer})"),
        "mapping": (["smoothness", "--dataset", SAMPLE, "--mapping", "f"],
                    f"f: cannot read mapping ({no_writer})"),
        "latents": (["run", "--artifact", valid / "art", "--backend", "golden", "--latents", "f",
                     "-o", "x.npz"], f"argument --latents: {seeked}"),
        "activity": (["size", "--config", valid / "net.yaml", "--activity", "f", "--sim", "none",
                      "--latency-budget-ms", 10, "-o", "s"], f"argument --activity: {seeked}"),
        "checkpoint": (["quantize", "f", "--config", valid / "net.yaml", "-o", "a"],
                       f"argument checkpoint: {seeked}"),
        "calib": (["quantize", valid / "ckpt.pt", "--config", valid / "net.yaml", "--calib", "f",
                   "-o", "a"], f"argument --calib: {seeked}"),
        "policy": (["cosim", "--policy", "f", "-o", "c"], f"argument --policy: {seeked}"),
        "result": (["compare", "f", "f"], f"argument a: {seeked}"),
        "manifest": (["run", "--artifact", "art", "--backend", "golden", "--latents",
                      valid / "x.npy", "-o", "x.npz"],
                     "art/manifest.json: unreadable manifest (a pipe (FIFO), expected a "
                     "regular file)"),
        "meta": (["smoothness", "--dataset", "ds"], f"ds/meta/info.json: cannot read "
                                                    f"({no_writer})"),
        "parquet": (["smoothness", "--dataset", "ds", "--episodes", 0],
                    "ds/data/chunk-000/episode_000000.parquet: cannot read parquet (a pipe "
                    "(FIFO), expected a regular file)"),
    }[kind]


@pytest.mark.parametrize("kind", ["config", "mapping", "latents", "activity", "checkpoint",
                                  "calib", "policy", "result", "manifest", "meta", "parquet"])
def test_a_fifo_that_nothing_writes_is_refused_not_waited_on_forever(valid, tmp_path, kind):
    """`cosim --mapping f` (f a mkfifo nothing writes) hung forever in open(), and so did
    every other input read with a plain open: --config, --latents, a checkpoint, a dataset's
    meta files. A YAML or JSON text input that stays an empty FIFO with no writer for 2 s is
    refused; one read by seeking (an .npy, a checkpoint, a run result, a parquet, an
    artifact's manifest) that is a FIFO at all is refused at once. Exit 2, one line naming
    the file, nothing written; the child is killed at 60 s, so a regression fails here."""
    args, expected = _fifo_input(valid, tmp_path, kind)
    before = sorted(p.name for p in tmp_path.iterdir())
    result = _cli_process(*args, cwd=tmp_path)
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1, result.stderr
    assert expected in result.stderr, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def _holds_open(pid: int, path: Path) -> bool:
    """Whether process ``pid`` has ``path`` open (its /proc/PID/fd links)."""
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except FileNotFoundError:
        return False
    for fd in fds:
        try:
            if os.readlink(f"/proc/{pid}/fd/{fd}") == str(path):
                return True
        except FileNotFoundError:
            continue
    return False


@pytest.mark.parametrize("how", ["process substitution", "writer first", "writer later"])
def test_a_config_read_from_a_pipe_that_a_process_writes_is_read(tmp_path, how):
    """`--config <(cat compact.yaml)` (bash's process substitution, a pipe), and a named
    FIFO whose writer opens it before the reader, or only once the reader has it open and
    found it empty with no writer (within the 2 s a FIFO is waited on), are read as the
    file: the refusal of a FIFO nothing writes must not take these."""
    import subprocess
    import sys
    import threading
    import time

    config = COMPACT_CONFIG.read_bytes()
    command = [sys.executable, "-m", "spinal_hw.cli", "latents", "-n", "1", "-o", "x.npy",
               "--config"]
    if how == "process substitution":
        result = subprocess.run(["bash", "-c", 'exec "$@" <(cat "$0")', str(COMPACT_CONFIG),
                                 *command], cwd=tmp_path, capture_output=True, text=True,
                                timeout=60)
        code, err = result.returncode, result.stderr
    else:
        fifo = tmp_path / "f"
        os.mkfifo(fifo)

        def write_first() -> None:
            with open(fifo, "wb") as f:   # waits for the reader to open it
                f.write(config)

        writer = threading.Thread(target=write_first, daemon=True)
        if how == "writer first":
            writer.start()
        child = subprocess.Popen([*command, str(fifo)], cwd=tmp_path, text=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            if how == "writer later":
                deadline = time.monotonic() + 60
                while (child.poll() is None and not _holds_open(child.pid, fifo)
                       and time.monotonic() < deadline):
                    time.sleep(0.01)
                time.sleep(0.5)   # the reader has read the FIFO empty, with no writer
                # Not blocking: a reader that gave up already would leave this open waiting.
                try:
                    fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
                except OSError:   # ENXIO: no reader has it open any more
                    pass
                else:
                    os.write(fd, config)
                    os.close(fd)
            _, err = child.communicate(timeout=60)
            code = child.returncode
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
            # Let a writer still waiting for a reader (the child never opened the FIFO) out.
            if writer.is_alive():
                os.close(os.open(fifo, os.O_RDONLY | os.O_NONBLOCK))
                writer.join(10)
    assert code == 0, err
    assert np.load(tmp_path / "x.npy").shape == (1, 4, 64)


@pytest.mark.parametrize("text, expected", [
    ("numerics:\n  input_bits: 4\n",
     CONTRADICTS_NUMERICS),
    ("network:\n  d_in: 16\narray:\n  columns: 2\n",
     CONTRADICTS_NETWORK)])
@pytest.mark.parametrize("command", [
    ["size", "--sim", "none", "--latency-budget-ms", 10, "-o", "out"],
    ["explore", "--latency-budget-ms", 10, "--families", "ice40", "--cache", "cache", "-o",
     "out"],
    ["estimate", "--no-fmax", "--families", "ice40", "--cache", "cache"]])
def test_size_estimate_explore_refuse_a_config_that_contradicts_the_artifact(
        valid, tmp_path, monkeypatch, command, text, expected):
    """`size --artifact A --config C` (and estimate, explore) modelled A's network and
    numerics and ignored C's without a word when they differed (--help said the config gave
    the network only without --artifact). Refused now, as generate, verify and run refuse
    it (check_beside_artifact), naming the field, before any search or synthesis, nothing
    written; a config that agrees with the artifact is still taken."""
    import spinal_hw.estimate
    import spinal_hw.size

    def never(*args, **kwargs):
        raise AssertionError("searched")

    monkeypatch.setattr(spinal_hw.size, "search", never)
    monkeypatch.setattr(spinal_hw.estimate, "estimate", never)
    (tmp_path / "c.yaml").write_text(text)
    monkeypatch.chdir(tmp_path)
    result = invoke(*command, "--artifact", valid / "art", "--config", "c.yaml")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"c.yaml: {expected}" in result.err, result.err
    assert sorted(os.listdir(tmp_path)) == ["c.yaml"]
    (tmp_path / "c.yaml").write_text("network:\n  d_in: 8\narray:\n  columns: 2\n")
    result = invoke(*command, "--artifact", valid / "art", "--config", "c.yaml")
    assert result.code == 3 and "AssertionError: searched" in result.err, result.err


@pytest.mark.parametrize("option, value, expected", [
    ("--seed", "x", "argument --seed: expected a whole number, not 'x'"),
    ("--seed", "4294967296", "argument --seed: must be in [0, 4294967295], not 4294967296"),
    ("--episodes", "two", "argument --episodes: expected a whole number, not 'two'"),
    ("--max-steps", "1e3", "argument --max-steps: expected a whole number, not '1e3'"),
    ("--image-size", "7.5", "argument --image-size: expected a whole number, not '7.5'")])
def test_record_whole_number_options_are_refused_in_the_projects_words(tmp_path, option,
                                                                       value, expected):
    """`record --seed x` gave argparse's own "invalid int value: 'x'", the only command
    whose integer options were bare type=int, and took a seed no other command's --seed
    takes (2**32 and up). Its seed is every command's SEED now, and its other counts are
    parsed as whole numbers in the same words (their ranges stay record_dataset's to name):
    exit 2, one line naming the option, nothing recorded."""
    result = invoke("record", "-o", tmp_path / "ds", option, value)
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert f"spinal-hw record: error: {expected} (see spinal-hw record --help)" in result.err
    assert not os.listdir(tmp_path)


@pytest.mark.parametrize("loader, call, expected", [
    ("latents", "from quantize.quantizer import load_latents as f; f(sys.argv[1], 8, 2)",
     "InputError: f: a pipe (FIFO), expected a regular file (a .npy array of latents "
     "[N, 2, 8] is read by seeking in it, not as a stream)"),
    ("checkpoint", "from quantize.spinal import load_state_dict_file as f; f(sys.argv[1])",
     "CheckpointError: f: a pipe (FIFO), expected a regular file (a checkpoint is read by "
     "seeking in it, not as a stream)"),
    ("result", "from sim.verify import load_result as f; f(sys.argv[1])",
     "InputError: f: a pipe (FIFO), expected a regular file (a run result is read by "
     "seeking in it, not as a stream)")])
def test_the_loaders_refuse_a_fifo_when_called_directly(tmp_path, loader, call, expected):
    """load_latents, load_state_dict_file and load_result called as a library (not through
    the CLI, whose INPUT_FILE check names the option first) waited forever in open() on a
    FIFO that nothing writes. Each refuses it now with its own error type, one line naming
    the file; the call runs in a child process killed at 60 s, so a regression fails here
    rather than hanging the suite."""
    import subprocess
    import sys

    os.mkfifo(tmp_path / "f")
    script = ("import sys\nfrom spinal_hw.errors import SpinalError\ntry:\n"
              f"    {call}\nexcept SpinalError as err:\n"
              "    print(f'{type(err).__name__}: {err}')\n")
    result = subprocess.run([sys.executable, "-c", script, "f"], cwd=tmp_path, env={
        **os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [expected], result.stdout


@pytest.mark.parametrize("command", [["size", "--sim", "none"], ["explore"]])
@pytest.mark.parametrize("value", ["x", "", "1e", "20MHz"])
@pytest.mark.parametrize("option", ["--clock-mhz", "--latency-budget-ms"])
def test_a_clock_or_budget_that_is_no_number_is_refused_in_the_projects_words(
        valid, tmp_path, command, value, option):
    """`size --clock-mhz x` gave argparse's own "invalid float value: 'x'", as did
    `--latency-budget-ms`, the last bare type=float options. They are NUMBER now, parsed in
    the words of every other numeric option (their ranges, NaN and infinity included, are
    still the config's clock rule and the search's budget rule,
    test_an_array_override_out_of_range_names_the_option): exit 2, one line naming the
    option, nothing written."""
    given = {"--latency-budget-ms": "10", "--clock-mhz": "20", option: value}
    result = invoke(*command, "--config", valid / "net.yaml",
                    *[word for pair in given.items() for word in pair], "-o", tmp_path / "out")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert (f"spinal-hw {command[0]}: error: argument {option}: expected a number, not "
            f"{value!r} (see spinal-hw {command[0]} --help)") in result.err, result.err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, expected", [
    (("input_bits: 8", "input_bits: 4"), "numerics.input_bits is 4, but the artifact was "
                                         "quantised with 8"),
    (("membrane_bits: 24", "membrane_bits: 20"), "numerics.membrane_bits is 20, but the "
                                                 "artifact was quantised with 24")])
def test_cosim_refuses_a_config_whose_numerics_contradict_the_artifact(
        episode, tmp_path, monkeypatch, edit, expected):
    """`cosim --artifact A --config C` ran A's numerics and named C as the design's config
    when C's numerics differed, without a word (and its summary's `estimate --config C
    --artifact A` is refused for it). Refused now, as generate, verify, run, size, estimate
    and explore refuse it (check_beside_artifact), naming the field, before the run,
    nothing written; the compact config the artifact was quantised with, given or the
    default, is still taken. (Its network is check_artifact's, against the policy.)"""
    import neurovla_host.cosim

    def never(*args, **kwargs):
        raise AssertionError("co-simulated")

    monkeypatch.setattr(neurovla_host.cosim, "cosimulate", never)
    ds, artifact = episode
    text = COMPACT_CONFIG.read_text()
    assert edit[0] in text
    (tmp_path / "c.yaml").write_text(text.replace(*edit))
    monkeypatch.chdir(tmp_path)
    command = ["cosim", "--dataset", ds, "--backend", "golden", "--artifact", artifact,
               "--max-steps", 2, "-o", "out"]
    result = invoke(*command, "--config", "c.yaml")
    assert result.code == 2 and len(result.err.splitlines()) == 1, result.err
    assert (f"c.yaml: {expected}; cosim runs the artifact's numerics: give the config it was "
            "quantised with (quantise again for another numerics)") in result.err, result.err
    assert sorted(os.listdir(tmp_path)) == ["c.yaml"]
    for config in (["--config", COMPACT_CONFIG], []):
        result = invoke(*command, *config)
        assert result.code == 3 and "AssertionError: co-simulated" in result.err, result.err
