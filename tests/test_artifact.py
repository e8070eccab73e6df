"""The artifact directory: round trip, memory files, integrity checks, atomic writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quantize.artifact import atomic_directory, load_artifact, save_artifact
from spinal_hw.config import NetworkConfig
from spinal_hw.errors import ArtifactError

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
    with pytest.raises(ArtifactError, match="'format_version' is 99, expected 1"):
        load_artifact(path)


def test_failed_write_leaves_nothing_and_keeps_the_previous_directory(tmp_path):
    out = tmp_path / "art"
    out.mkdir()
    (out / "keep.txt").write_text("previous")

    def fill(root):
        (root / "half.txt").write_text("partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_directory(out, fill)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["art"]
    assert (out / "keep.txt").read_text() == "previous"
    atomic_directory(out, lambda root: (root / "new.txt").write_text("ok"))
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["art"]
