"""The recorder: determinism, the LeRobot v2.1 layout, the committed sample and its mapping."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from neurovla_host.lerobot import LeRobotDataset
from neurovla_host.mapping import PolicyDataset, match_mapping
from neurovla_host.recorder import (
    CAMERA,
    DEFAULT_SAMPLE,
    FLOAT_FEATURES,
    RENDER_EVERY,
    SAMPLE_SEED,
    feature_stats,
    record_dataset,
    record_episode,
)
from neurovla_host.robot_sim import ArmSim
from spinal_hw.cli import main
from spinal_hw.config import load_config

from .conftest import CONFIGS

STATS = ("mean", "std", "min", "max", "q01", "q99")


def _parquet(root: Path, episode: int) -> dict[str, np.ndarray]:
    table = pq.read_table(root / f"data/chunk-000/episode_{episode:06d}.parquet")
    return {name: np.asarray(table.column(name).to_pylist()) for name in table.column_names}


@pytest.fixture(scope="module")
def sample() -> LeRobotDataset:
    return LeRobotDataset(DEFAULT_SAMPLE)


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "short"
    record_dataset(out, episodes=2, seed=3, max_steps=40)
    return out


def _record_in_a_fresh_process(out: Path) -> Path:
    code = (f"from neurovla_host.recorder import record_dataset; "
            f"record_dataset({str(out)!r}, episodes=2, seed=3, max_steps=40)")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[1])
    return out


#: How far two recordings of one seed's video may differ once decoded, in 8-bit levels.
#: Once (a full-suite run on a loaded 2-core machine, 2026-12-17) two fresh processes wrote
#: videos whose bytes differed, decoded up to 7 levels apart, while every other file was the
#: same, the image statistics of meta/ included: the frames were the same, what x264 (one
#: thread) made of them was not. Its cause is not established; another seed's video is
#: far beyond this (test_another_seed_gives_another_layout).
VIDEO_LEVELS = 16


def test_same_seed_gives_the_same_values_and_bytes(short, tmp_path):
    """Two recordings of one seed, each in a fresh interpreter as ``spinal-hw record`` runs:
    byte for byte the same files, the videos within :data:`VIDEO_LEVELS` once decoded.
    Inside a process other tests have used, the same seed gave the same values but camera
    pixels a few levels apart (twice in full-suite runs; the cause, some process-wide state
    the renderer reads, is not pinned down), so the values are compared with this process's
    recording and the files between fresh processes."""
    one = _record_in_a_fresh_process(tmp_path / "one")
    again = _record_in_a_fresh_process(tmp_path / "again")
    for e in (0, 1):
        a, b, c = _parquet(short, e), _parquet(one, e), _parquet(again, e)
        assert a.keys() == b.keys() == c.keys()
        for name in a:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
            np.testing.assert_array_equal(b[name], c[name], err_msg=name)
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(short) for p in short.rglob("*") if p.is_file())
    for f in files:
        if f.suffix == ".mp4":
            assert _video_levels(one / f, again / f) <= VIDEO_LEVELS, f
        else:
            assert (one / f).read_bytes() == (again / f).read_bytes(), f


def _video_levels(a: Path, b: Path) -> int:
    """The largest difference between two videos' decoded frames, in 8-bit levels (0 when
    only the container's bytes differ); the frame counts must agree."""
    import av

    frames = []
    for path in (a, b):
        with av.open(str(path)) as container:
            frames.append([f.to_ndarray(format="rgb24").astype(int)
                           for f in container.decode(video=0)])
    assert len(frames[0]) == len(frames[1]) > 0, (a.name, len(frames[0]), len(frames[1]))
    return max(int(abs(x - y).max()) for x, y in zip(*frames, strict=True))


def test_same_seed_renders_the_same_frames():
    """The camera images before encoding: a video mismatch above with equal frames here is
    the encoder's, not the renderer's."""
    runs = []
    for _ in range(2):
        sim = ArmSim(image_size=48)
        try:
            runs.append(record_episode(sim, 3, 1, max_steps=30).frames)
        finally:
            sim.close()
    assert len(runs[0]) == len(runs[1]) > 1
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_another_seed_gives_another_layout(short, tmp_path):
    other = tmp_path / "other"
    record_dataset(other, episodes=1, seed=4, max_steps=40)
    a, b = _parquet(short, 0), _parquet(other, 0)
    assert not np.array_equal(a["state.eef_position"], b["state.eef_position"])
    # Another scene is far more than the tolerance the same seed's video is held to.
    video = next(short.rglob("episode_000000.mp4")).relative_to(short)
    assert _video_levels(short / video, other / video) > 4 * VIDEO_LEVELS


def test_short_recording_has_the_v21_layout(short):
    info = json.loads((short / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1"
    assert info["fps"] == 200 and info["total_frames"] == 80 and info["total_episodes"] == 2
    ds = LeRobotDataset(short)
    assert ds.camera_keys == [CAMERA]
    for e in (0, 1):
        assert ds.data_path(e).exists() and ds.video_path(e, CAMERA).exists()
    stats = json.loads((short / "meta/stats.json").read_text())
    for name, feat in info["features"].items():
        assert set(STATS) <= set(stats[name]), name
        if feat["dtype"] != "video":
            assert len(stats[name]["q99"]) == feat["shape"][0], name
    per_episode = [json.loads(line) for line in
                   (short / "meta/episodes_stats.jsonl").read_text().splitlines()]
    assert [p["stats"]["timestamp"]["count"] for p in per_episode] == [[40], [40]]


def test_stats_are_per_element():
    x = np.stack([np.arange(101.0), -np.arange(101.0)], axis=1)
    s = feature_stats(x)
    assert s["mean"] == [50.0, -50.0] and s["min"] == [0.0, -100.0]
    assert s["q01"] == [1.0, -99.0] and s["q99"] == [99.0, -1.0]


#: How far a regenerated float may stray from the committed sample. On the machine that
#: recorded it the sample regenerates byte for byte; on another CPU (AMD EPYC with AVX2, no
#: AVX-512) the same code and seed give floats up to 2.1e-12 apart, as MuJoCo's and numpy's
#: results depend on the vector units, so equality would test the CPU. A change to the
#: simulation, the expert or the seeding moves values by far more.
REGENERATION_TOLERANCE = 1e-9


def test_sample_is_regenerated_value_for_value(sample):
    # episode 1 meets the obstacle at 0.9 s: 220 rows cover the first contact and reflex
    sim = ArmSim(image_size=0)
    rec = record_episode(sim, SAMPLE_SEED, 1, max_steps=220)
    committed = _parquet(DEFAULT_SAMPLE, 1)
    assert rec.length == 220
    for name in FLOAT_FEATURES:
        np.testing.assert_allclose(rec.columns[name], committed[name][:220], err_msg=name,
                                   rtol=REGENERATION_TOLERANCE, atol=REGENERATION_TOLERANCE)
    np.testing.assert_array_equal(rec.columns["annotation.obstacle_contact"],
                                  committed["annotation.obstacle_contact"][:220])
    event = json.loads((DEFAULT_SAMPLE / "meta/episodes.jsonl").read_text()
                       .splitlines()[1])["reflex_events"][0]
    got = rec.reflex_events[0]
    assert got.keys() == event.keys()
    assert (got["time"], got["phase"]) == (event["time"], event["phase"])
    np.testing.assert_allclose(got["normal"], event["normal"], rtol=0,
                               atol=REGENERATION_TOLERANCE)


def test_sample_fits_the_repository_and_the_policy_config(sample):
    size = sum(p.stat().st_size for p in DEFAULT_SAMPLE.rglob("*") if p.is_file())
    assert size <= 20 * 2 ** 20
    assert sample.fps == 200 and sample.robot_type == "spinal_arm7"
    mapping = match_mapping(sample)
    assert Path(mapping.source).name == "spinal_arm7_pick_place.yaml"
    policy = PolicyDataset(sample)
    config = load_config(CONFIGS / "compact.yaml")
    assert policy.state_dim == config.policy.state_dim == 14
    assert policy.action_dim == config.network.d_out == 7
    assert policy.missing_channels == ()
    assert policy.state_names[-6:] == [f"wrench[{i}]" for i in range(6)]


def test_sample_reads_through_the_policy_dataset(sample):
    policy = PolicyDataset(sample)
    columns = _parquet(DEFAULT_SAMPLE, 3)
    ep = policy.episode(3)
    rows = sample.episode_info(3).length
    assert ep.states.shape == (rows, 14) and ep.actions.shape == (rows, 7)
    np.testing.assert_allclose(ep.states[:, 8:], columns["state.wrench"], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ep.states[:, :3], columns["state.eef_position"], atol=1e-6)
    assert set(np.unique(ep.actions[:, 6])) == {-1.0, 1.0}
    assert np.abs(ep.actions[:, :6]).max() <= 1.0
    assert ep.task == sample.task(3) and "cube" in ep.task


def test_video_has_one_frame_per_row_held_between_renders(sample):
    rows = sample.episode_info(0).length
    frames = sample.frames(0, CAMERA, [0, 1, RENDER_EVERY - 1, RENDER_EVERY, 600, rows - 1])
    assert frames.shape == (6, 96, 96, 3)
    held = np.abs(frames[0].astype(int) - frames[2].astype(int)).mean()
    moved = np.abs(frames[0].astype(int) - frames[4].astype(int)).mean()
    assert held < 1.0 < moved


def test_obstacle_episodes_spike_and_the_expert_withdraws(sample):
    episodes = [json.loads(line) for line in
                (DEFAULT_SAMPLE / "meta/episodes.jsonl").read_text().splitlines()]
    assert sum(e["obstacle"] for e in episodes) >= 2
    assert all(e["success"] for e in episodes)
    for e in episodes:
        cols = sample.read_columns(e["episode_index"], ["state.wrench", "action.delta_eef_position",
                                                       "annotation.obstacle_contact"])
        contact = cols["annotation.obstacle_contact"].astype(bool)
        force = np.linalg.norm(cols["state.wrench"][:, :3], axis=1)
        if not e["obstacle"]:
            assert not contact.any() and not e["reflex_events"]
            assert force.max() < 3.0
            continue
        onset = int(np.flatnonzero(contact)[0])
        assert force[onset:onset + 4].max() > 4.0
        event = e["reflex_events"][0]
        row = round(event["time"] * 200)
        assert onset <= row <= onset + 4
        # the step after detection moves the command back along the contact normal
        away = cols["action.delta_eef_position"][row] @ np.asarray(event["normal"])
        assert away > 0.0005


def _expect_error(capsys, args, message):
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err, err
    assert err.count("\n") == 1, "one line"


def test_bad_arguments_are_one_line_exit_2(tmp_path, capsys):
    _expect_error(capsys, ["record", "--out", tmp_path / "a", "--episodes", "0"],
                  "--episodes must be an integer in [1, 1000], not 0")
    _expect_error(capsys, ["record", "--out", tmp_path / "a", "--max-steps", "0"],
                  "--max-steps must be a positive integer")
    _expect_error(capsys, ["record", "--out", tmp_path / "a", "--image-size", "33"],
                  "--image-size must be an even integer")
    assert not (tmp_path / "a").exists()
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "notes.txt").write_text("keep me")
    _expect_error(capsys, ["record", "--out", precious, "--episodes", "1"],
                  "precious: exists and is not a dataset")
    assert (precious / "notes.txt").read_text() == "keep me"


def test_a_failed_recording_leaves_the_previous_dataset(short, tmp_path):
    out = tmp_path / "ds"
    record_dataset(out, episodes=1, seed=3, max_steps=10)
    before = (out / "meta/info.json").read_bytes()

    def boom(rec):
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        record_dataset(out, episodes=1, seed=5, max_steps=10, progress=boom)
    assert (out / "meta/info.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_record_command_writes_a_readable_dataset(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["record", "--out", str(out), "--episodes", "1", "--max-steps", "12"]) == 0
    assert "1 episodes, 12 rows at 200 Hz" in capsys.readouterr().out
    ep = PolicyDataset(out).episode(0)
    assert ep.states.shape == (12, 14)


def test_a_dataset_it_did_not_record_is_not_replaced(tmp_path, capsys):
    """Any LeRobot dataset has a ``meta/info.json``; only one this recorder wrote (its
    ``recorder`` entry) is its own output, so a real recording is not replaced by a
    simulated one without --force."""
    foreign = tmp_path / "real"
    (foreign / "meta").mkdir(parents=True)
    info = json.loads((DEFAULT_SAMPLE / "meta" / "info.json").read_text())
    del info["recorder"]
    (foreign / "meta" / "info.json").write_text(json.dumps(info))
    (foreign / "data").mkdir()
    (foreign / "data" / "episode_000000.parquet").write_bytes(b"recorded elsewhere")
    _expect_error(capsys, ["record", "--out", foreign, "--episodes", "1", "--max-steps", "3"],
                  "real: exists and is not a dataset")
    assert (foreign / "data" / "episode_000000.parquet").read_bytes() == b"recorded elsewhere"
    # Its own recording is replaced as before.
    ours = tmp_path / "ours"
    assert main(["record", "--out", str(ours), "--episodes", "1", "--max-steps", "3"]) == 0
    assert main(["record", "--out", str(ours), "--episodes", "1", "--max-steps", "4"]) == 0
    capsys.readouterr()
