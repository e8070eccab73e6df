"""The artifact directory: round trip, memory files, integrity checks, atomic writes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from quantize import artifact as artifact_module
from quantize.artifact import FLOAT_MODEL, load_artifact, save_artifact
from quantize.spinal import build_model
from spinal_hw.cli import main
from spinal_hw.config import NetworkConfig
from spinal_hw.errors import ArtifactError, CheckpointError, OutputError
from spinal_hw.fsutil import sha256_file

from .conftest import quantised


@pytest.fixture()
def saved(tmp_path):
    net = NetworkConfig(d_in=5, hidden=7, blocks=1, integrator=6, d_out=2)
    _, artifact = quantised(net, 0)
    save_artifact(artifact, tmp_path / "art")
    return artifact, tmp_path / "art"


def test_round_trip_preserves_every_array(saved):
    artifact, path = saved
    loaded = load_artifact(path)
    assert loaded.config == artifact.config
    assert loaded.input_scale == artifact.input_scale
    for a, b in zip(artifact.layers, loaded.layers, strict=True):
        assert a.scalars() == b.scalars()
        for name in ("weight", "rowsum", "bias", "beta", "threshold", "gain_table",
                     "out_bias", "scale"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (a.name, name)


def _read_hex(path, bits):
    words = np.array([int(line, 16) for line in path.read_text().split()], dtype=np.int64)
    return np.where(words >= 1 << (bits - 1), words - (1 << bits), words)


def test_memory_files_hold_the_words_input_major(saved):
    artifact, path = saved
    manifest = json.loads((path / "manifest.json").read_text())
    for layer, entry in zip(artifact.layers, manifest["layers"], strict=True):
        mem = entry["mem"]["weight"]
        words = _read_hex(path / mem["file"], mem["width"])
        assert mem["depth"] == layer.n_in * layer.n_out
        assert np.array_equal(words.reshape(layer.n_in, layer.n_out), layer.weight.T)
        bias = entry["mem"]["bias"]
        assert np.array_equal(_read_hex(path / bias["file"], bias["width"]), layer.bias)


def test_manifest_lists_sha256_of_every_file(saved):
    _, path = saved
    manifest = json.loads((path / "manifest.json").read_text())
    on_disk = {str(p.relative_to(path)) for p in path.rglob("*") if p.is_file()}
    assert set(manifest["files"]) == on_disk - {"manifest.json"}
    assert all(len(d) == 64 for d in manifest["files"].values())


def test_a_changed_file_is_detected(saved):
    _, path = saved
    target = next((path / "mem").glob("lif_in.bias.hex"))
    target.write_text(target.read_text().replace("0", "1", 1))
    with pytest.raises(ArtifactError, match=r"lif_in\.bias\.hex: sha256 differs"):
        load_artifact(path)


def test_missing_or_foreign_directories_are_refused(tmp_path, saved):
    with pytest.raises(ArtifactError, match="no manifest"):
        load_artifact(tmp_path)
    _, path = saved
    manifest = json.loads((path / "manifest.json").read_text())
    manifest["format_version"] = 99
    (path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="'format_version' is 99, expected 2"):
        load_artifact(path)


def _edit(path, mutate, resign=False):
    """Rewrite the manifest through ``mutate``; ``resign`` recomputes its digests, as a
    writer with a bug would, so that the field checks behind them are reached."""
    mpath = path / "manifest.json"
    manifest = json.loads(mpath.read_text())
    mutate(manifest)
    if resign:
        manifest.pop(artifact_module.DIGEST_FIELD, None)
        manifest[artifact_module.SECTIONS_FIELD] = artifact_module._section_digests(manifest)
        manifest[artifact_module.DIGEST_FIELD] = artifact_module._digest(manifest)
    mpath.write_text(json.dumps(manifest, indent=2))


def _refused(path, pattern):
    with pytest.raises(ArtifactError, match=pattern) as err:
        load_artifact(path)
    assert "\n" not in str(err.value), "one line"


def _weight_file(manifest):
    return manifest["layers"][0]["arrays"]["weight"]


def test_a_file_dropped_from_the_list_is_refused(saved):
    _, path = saved
    _edit(path, lambda m: m["files"].pop(_weight_file(m)))
    _refused(path, r"field 'files' changed after the artifact was written")
    _edit(path, lambda m: None, resign=True)
    _refused(path, r"lif_in\.weight\.npy: not listed in the manifest's 'files'")


def test_an_array_dropped_from_files_and_layer_is_refused(saved):
    _, path = saved

    def drop(m):
        rel = _weight_file(m)
        del m["files"][rel]
        (path / rel).unlink()
        del m["layers"][0]["arrays"]["weight"]

    _edit(path, drop, resign=True)
    _refused(path, r"field 'layers\[0\]\.arrays\.weight' is missing")


def test_an_extra_or_missing_file_is_refused(saved):
    _, path = saved
    (path / "mem" / "notes.txt").write_text("mine")
    _refused(path, r"mem/notes\.txt: not listed in the manifest's 'files'")
    (path / "mem" / "notes.txt").unlink()
    (path / "mem" / "lif_in.bias.hex").unlink()
    _refused(path, r"lif_in\.bias\.hex: listed in the manifest but missing")


@pytest.mark.parametrize(("mutate", "field"), [
    (lambda m: m["config"]["numerics"].update(weight_bits=4), "config"),
    (lambda m: m["config"]["array"].update(clock_mhz=999.0), "config"),
    (lambda m: m["layers"][1].update(prod_shift=m["layers"][1]["prod_shift"] + 1),
     r"layers\[1\]"),
    (lambda m: m["layers"][0]["mem"]["weight"].update(width=3), r"layers\[0\]"),
    (lambda m: m["input"].update(scale=m["input"]["scale"] * 2), "input"),
    (lambda m: m["provenance"].update(checkpoint="elsewhere.pt"), "provenance"),
])
def test_an_edited_field_is_refused_by_name(saved, mutate, field):
    _, path = saved
    _edit(path, mutate)
    _refused(path, rf"field '{field}' changed after the artifact was written")


def test_an_edited_digest_is_refused(saved):
    _, path = saved
    _edit(path, lambda m: m.update(manifest_sha256="0" * 64))
    _refused(path, r"field 'manifest_sha256' differs from the manifest's content")


def test_a_manifest_without_files_is_one_line(saved):
    _, path = saved
    _edit(path, lambda m: m.pop("files"))
    _refused(path, r"manifest\.json: field 'files' is missing")


def test_a_version_1_artifact_asks_to_requantise(saved):
    _, path = saved
    _edit(path, lambda m: m.update(format_version=1))
    _refused(path, r"'format_version' is 1, expected 2 .*re-run spinal-hw quantize")


def _mis_shape(path):
    def mutate(m):
        rel = _weight_file(m)
        np.save(path / rel, np.zeros((2, 2), dtype=np.int64))
        m["files"][rel] = sha256_file(path / rel)
    return mutate


@pytest.mark.parametrize(("mutate", "pattern"), [
    (lambda m: m.pop("layers"), r"field 'layers' is missing"),
    (lambda m: m.update(layers="lif"), r"field 'layers' is 'lif', expected a list"),
    (lambda m: m.update(layers=[]), r"field 'layers' is empty"),
    (lambda m: m["layers"].__setitem__(0, 3), r"field 'layers\[0\]' is int, expected an "),
    (lambda m: m["layers"][0].update(n_in="5"),
     r"field 'layers\[0\]\.n_in' is '5', expected an integer"),
    (lambda m: m["layers"][0].pop("acc_bits"), r"field 'layers\[0\]\.acc_bits' is missing"),
    (lambda m: m["layers"][0].update(norm=1), r"field 'layers\[0\]\.norm' is 1, expected "
                                               r"true or false"),
    (lambda m: m["layers"][0].update(kind="relu"),
     r"field 'layers\[0\]\.kind' is 'relu', expected one of lif, integrator"),
    (lambda m: m["layers"][0]["arrays"].update(weight=7),
     r"field 'layers\[0\]\.arrays\.weight' is 7, expected a string"),
    (lambda m: m["layers"][0]["arrays"].update(weight="../../etc/passwd"),
     r"field 'layers\[0\]\.arrays\.weight' is '\.\./\.\./etc/passwd', which is not listed"),
    (lambda m: m["layers"][-1]["arrays"].update(threshold=m["layers"][0]["arrays"]["bias"]),
     r"field 'layers\[2\]\.arrays\.threshold' is unexpected"),
    (lambda m: m["layers"][0]["mem"].update(weight=[]),
     r"field 'layers\[0\]\.mem\.weight' is \[\], expected an object"),
    (lambda m: m["input"].update(scale=-1.0), r"field 'input\.scale' is -1\.0, expected a "
                                               r"positive"),
    (lambda m: m["input"].pop("bits"), r"field 'input\.bits' is missing"),
    (lambda m: m.update(files=[]), r"field 'files' is \[\], expected an object"),
    (lambda m: m.update(provenance=None), r"field 'provenance' is None, expected an object"),
    (lambda m: m.update(extra=1), r"field 'extra' is unexpected"),
    (lambda m: m["config"].update(numerics="fast"), r"config"),
])
def test_a_malformed_manifest_is_one_line(saved, mutate, pattern):
    _, path = saved
    _edit(path, mutate, resign=True)
    _refused(path, pattern)


def test_a_manifest_that_is_no_object_is_one_line(saved):
    _, path = saved
    (path / "manifest.json").write_text("[]")
    _refused(path, r"manifest\.json: is list, expected a JSON object")
    (path / "manifest.json").write_bytes(b"\xff")
    _refused(path, r"manifest\.json: unreadable manifest")


def test_a_mis_shaped_array_is_refused(saved):
    _, path = saved
    _edit(path, _mis_shape(path), resign=True)
    _refused(path, r"lif_in\.weight\.npy: int64 \[2, 2\] contradicts the manifest "
                   r"\(layers\[0\]: int64 \[7, 5\]\)")


def test_the_cli_reports_a_broken_artifact_in_one_line(saved, tmp_path, capsys):
    _, path = saved
    _edit(path, lambda m: m.pop("files"))
    code = main(["generate", "--artifact", str(path), "-o", str(tmp_path / "rtl")])
    err = capsys.readouterr().err
    assert code == 2 and "field 'files' is missing" in err and err.count("\n") == 1, err
    assert not (tmp_path / "rtl").exists()


def test_save_refuses_a_foreign_directory_unless_forced(saved, tmp_path):
    artifact, _ = saved
    out = tmp_path / "notes"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError, match=r"notes: exists and is not a spinal-hw artifact "
                                          r"directory; refusing to replace it \(pass --force"):
        save_artifact(artifact, out)
    assert (out / "notes.txt").read_text() == "keep me"
    save_artifact(artifact, out, force=True)
    assert load_artifact(out).layers[0].name == artifact.layers[0].name
    save_artifact(artifact, out)  # an artifact is replaced without force
    assert sorted(p.name for p in tmp_path.iterdir()) == ["art", "notes"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="a file is never replaced by a directory"):
        save_artifact(artifact, tmp_path / "file", force=True)


def test_the_float_model_comes_from_disk_and_a_broken_one_names_its_file(saved, tmp_path):
    artifact, _ = saved
    with pytest.raises(ArtifactError) as err:
        artifact.load_float_model()
    assert str(err.value) == "this artifact was not loaded from disk: no float model"
    net = artifact.config.network
    good = build_model(net, 0).state_dict()
    broken = {k: v for k, v in good.items() if k != "fc2.weight"}

    def with_float(state):
        def extra(root):
            (root / FLOAT_MODEL).parent.mkdir(parents=True)
            torch.save(state, root / FLOAT_MODEL)
        return extra

    save_artifact(artifact, tmp_path / "good", with_float(good))
    model = load_artifact(tmp_path / "good").load_float_model()
    assert all(torch.equal(v, good[k]) for k, v in model.state_dict().items())
    save_artifact(artifact, tmp_path / "broken", with_float(broken))
    with pytest.raises(CheckpointError) as err:
        load_artifact(tmp_path / "broken").load_float_model()
    assert str(err.value) == f"{tmp_path / 'broken' / FLOAT_MODEL}: missing key 'fc2.weight'"


@pytest.mark.parametrize("manifest", ['{"format": "another-tool", "format_version": 2}',
                                      '["spinal-hw-artifact"]'])
def test_save_refuses_a_directory_with_another_tools_manifest(saved, tmp_path, manifest):
    # only a manifest of this format marks a directory as replaceable
    artifact, _ = saved
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "manifest.json").write_text(manifest)
    with pytest.raises(OutputError, match=r"theirs: exists and is not a spinal-hw artifact"):
        save_artifact(artifact, out)
    assert (out / "manifest.json").read_text() == manifest


def test_check_outside_refuses_a_path_inside_the_artifact(tmp_path):
    from quantize.artifact import check_outside

    art = tmp_path / "art"
    (art / "mem").mkdir(parents=True)
    (tmp_path / "link").symlink_to(art)
    for inside in (art / "rtl", art / "mem" / "w.vcd", tmp_path / "link" / "r.npz"):
        with pytest.raises(OutputError, match=r"is inside the artifact .*manifest lists every"):
            check_outside(inside, art)
    for outside in (tmp_path / "rtl", art, tmp_path):
        check_outside(outside, art)  # beside it, it (check_inputs' case), above it
    check_outside(art / "rtl", None)
