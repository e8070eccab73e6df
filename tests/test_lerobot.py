"""The LeRobot v2.1 reader on the shared recordings: episodes, columns, frames, the time base
and one-line errors (the mapping to the policy's vectors: tests/test_mapping.py)."""

from __future__ import annotations

import json
import shutil

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from neurovla_host.lerobot import LeRobotDataset
from neurovla_host.mapping import PolicyDataset
from spinal_hw.errors import DatasetError

from .conftest import ROOT, SHARED

DATA = SHARED / "data" / "neurovla_sim_pick_place"
MAPPING = ROOT / "spinal_hw" / "configs" / "mappings" / "neurovla_sim_pick_place.yaml"


@pytest.fixture(scope="module")
def ds():
    return LeRobotDataset(DATA)


def parquet(episode, *columns):
    table = pq.read_table(DATA / f"data/chunk-000/episode_{episode:06d}.parquet",
                          columns=list(columns))
    return {c: np.array(table.column(c).to_pylist()) for c in columns}


def copy_dataset(tmp_path, drop=(), info=None, stats=None):
    """Episode 0 of the shared dataset in ``tmp_path``, optionally broken."""
    root = tmp_path / "ds"
    (root / "data" / "chunk-000").mkdir(parents=True)
    shutil.copytree(DATA / "meta", root / "meta")
    (root / "meta").chmod(0o755)
    for f in (root / "meta").iterdir():
        f.chmod(0o644)
    episodes = (DATA / "meta" / "episodes.jsonl").read_text().splitlines()[:1]
    (root / "meta" / "episodes.jsonl").write_text("\n".join(episodes) + "\n")
    table = pq.read_table(DATA / "data/chunk-000/episode_000000.parquet")
    pq.write_table(table.drop_columns(list(drop)),
                   root / "data/chunk-000/episode_000000.parquet")
    if info:
        data = json.loads((root / "meta" / "info.json").read_text())
        data.update(info)
        (root / "meta" / "info.json").write_text(json.dumps(data))
    if stats:
        data = json.loads((root / "meta" / "stats.json").read_text())
        stats(data)
        (root / "meta" / "stats.json").write_text(json.dumps(data))
    return root


def test_lists_episodes_with_lengths_and_tasks(ds):
    assert [e.index for e in ds.episodes] == [0, 1, 2, 3]
    assert [e.length for e in ds.episodes] == [412, 411, 398, 446]
    tasks = [json.loads(line)["task"]
             for line in (DATA / "meta" / "tasks.jsonl").read_text().splitlines()]
    assert [ds.task(i) for i in range(4)] == tasks
    assert ds.fps == 30 and "video.ego_view" in ds.camera_keys
    with pytest.raises(DatasetError, match=r"episodes\.jsonl: no episode 9"):
        ds.task(9)


def test_columns_equal_the_values_pyarrow_reads(ds):
    names = ["state.eef_position", "state.gripper_width", "action.gripper_close",
             "timestamp", "frame_index"]
    got = ds.read_columns(1, names)
    ref = parquet(1, *names)
    for name in names:
        np.testing.assert_array_equal(got[name], ref[name])
    assert got["state.gripper_width"].shape == (411, 6)
    assert got["frame_index"].shape == (411,)
    assert "state.joints_velocity" in ds.read_columns(0)


def test_decoded_frames_are_rgb_uint8_and_seeking_agrees_with_sequential_decoding(ds):
    wanted = [0, 1, 57, 180]
    with av.open(str(ds.video_path(2, "video.ego_view"))) as container:
        sequential = {}
        for i, frame in enumerate(container.decode(video=0)):
            if i in wanted:
                sequential[i] = frame.to_ndarray(format="rgb24")
            if i >= max(wanted):
                break
    for i in wanted[::-1]:  # one seek per call, latest first
        frame = ds.frame(2, "video.ego_view", i)
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
        np.testing.assert_array_equal(frame, sequential[i])
    batch = ds.frames(2, "video.ego_view", [180, 57, 57])
    np.testing.assert_array_equal(batch[0], sequential[180])
    np.testing.assert_array_equal(batch[2], sequential[57])
    assert ds.frame(2, "video.base_view", 397).shape == (480, 640, 3)


def test_frames_the_video_lacks_are_named(ds):
    with pytest.raises(DatasetError, match=r"episode_000002\.mp4: no frame 398 in the video "
                                           r"of camera 'video.ego_view'"):
        ds.frame(2, "video.ego_view", 398)
    with pytest.raises(DatasetError, match=r"video\.base_view/episode_000000\.mp4: cannot "
                                           r"decode video for camera 'video.base_view'"):
        ds.frame(0, "video.base_view", 0)
    with pytest.raises(DatasetError, match=r"no camera feature 'video\.wrist'"):
        ds.frame(0, "video.wrist", 0)


def test_unreadable_video_is_a_one_line_error_naming_file_and_camera(tmp_path):
    root = copy_dataset(tmp_path)
    video = root / "videos/chunk-000/video.ego_view/episode_000000.mp4"
    video.parent.mkdir(parents=True)
    video.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 8)
    with pytest.raises(DatasetError) as err:
        LeRobotDataset(root).frame(0, "video.ego_view", 0)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{video}: cannot decode video for camera 'video.ego_view'")


def test_dataset_missing_a_required_column_names_the_parquet_and_column(tmp_path):
    root = copy_dataset(tmp_path, drop=["action.delta_eef_position"])
    policy = PolicyDataset(root)
    with pytest.raises(DatasetError, match=r"episode_000000\.parquet: missing column "
                                           r"'action\.delta_eef_position'"):
        policy.episode(0)


@pytest.mark.parametrize("fps", [60, 29.6, 30.4])
def test_an_fps_the_timestamps_contradict_is_named_with_both_rates(tmp_path, fps):
    root = copy_dataset(tmp_path, info={"fps": fps})
    policy = PolicyDataset(root)
    with pytest.raises(DatasetError, match=rf"info\.json: field 'fps' is {fps:g} Hz but the "
                                           rf"timestamps of episode_000000\.parquet advance "
                                           rf"at 30 Hz \(median step 33\.33 ms\), more than "
                                           rf"1% apart") as info:
        policy.episode(0)
    assert "\n" not in str(info.value)
    with pytest.raises(DatasetError, match="field 'fps'"):
        LeRobotDataset(root).read_columns(0, ["timestamp"])


@pytest.mark.parametrize("fps", [30, 30.2, 29.8])
def test_an_fps_within_one_percent_of_the_timestamps_is_accepted(tmp_path, fps):
    root = copy_dataset(tmp_path, info={"fps": fps})
    assert len(PolicyDataset(root).episode(0).states) == 412


def test_timestamps_that_do_not_increase_are_named(tmp_path):
    root = copy_dataset(tmp_path)
    path = root / "data/chunk-000/episode_000000.parquet"
    table = pq.read_table(path)
    i = table.schema.get_field_index("timestamp")
    stuck = pa.array(np.zeros(table.num_rows, dtype=np.float32))
    pq.write_table(table.set_column(i, "timestamp", stuck), path)
    with pytest.raises(DatasetError, match=r"episode_000000\.parquet: column 'timestamp' does "
                                           r"not increase"):
        PolicyDataset(root).episode(0)


def test_meta_files_that_are_not_utf8_are_named(tmp_path):
    root = copy_dataset(tmp_path)
    info = root / "meta" / "info.json"
    text = info.read_bytes()
    info.write_bytes(text.replace(b'"codebase_version"', b'"codebase_\xffversion"', 1))
    with pytest.raises(DatasetError, match=r"info\.json: not UTF-8 text \(byte 0xff at "
                                           r"offset \d+\)") as err:
        LeRobotDataset(root)
    assert "\n" not in str(err.value)
    info.write_bytes(text)
    episodes = root / "meta" / "episodes.jsonl"
    episodes.write_bytes(episodes.read_bytes().replace(b"{", b"\x80{", 1))
    with pytest.raises(DatasetError, match=r"episodes\.jsonl: not UTF-8 text \(byte 0x80"):
        LeRobotDataset(root)


@pytest.mark.parametrize("name", ["info.json", "stats.json", "episodes.jsonl"])
def test_a_metadata_file_linked_to_an_endless_device_is_refused_by_its_size(tmp_path, name):
    """A link to /dev/zero was read until the machine's memory ran out."""
    root = copy_dataset(tmp_path)
    meta = root / "meta" / name
    meta.unlink()
    meta.symlink_to("/dev/zero")
    with pytest.raises(DatasetError, match=rf"^{meta}: larger than 64 MiB, not a dataset's "
                                           r"metadata \(JSON\)$"):
        _ = LeRobotDataset(root).stats  # read when first used


@pytest.mark.parametrize("chunks", [0, -3, 2.5, True, "1000", None])
def test_a_chunks_size_that_is_not_a_positive_integer_is_named(tmp_path, chunks):
    """`info.json` with `chunks_size: 0` (found by the nightly bad-input profile) stopped
    `cosim` with a ZeroDivisionError (exit 3) when it located the first episode's parquet;
    2.5 or true were truncated to a chunk size nobody wrote. Refused when the dataset opens."""
    root = copy_dataset(tmp_path, info={"chunks_size": chunks})
    with pytest.raises(DatasetError, match=rf"info\.json: field 'chunks_size' must be a "
                                           rf"positive integer, not {chunks!r}"):
        LeRobotDataset(root)


@pytest.mark.parametrize("feature", [None, 7, "float32", [1, 2], {"dtype": 3},
                                     {"dtype": "float32", "shape": "six"},
                                     {"dtype": "float32", "shape": [6, -1]},
                                     {"dtype": "float32", "shape": [True]}])
def test_a_feature_that_is_not_a_dtype_and_shape_is_named(tmp_path, feature):
    """`info.json` with `features: {"state.wrench": null}` (found by the nightly bad-input
    profile) stopped `cosim` with an AttributeError (exit 3) when it looked for the video
    columns; a shape of "six" reached numpy. Refused when the dataset opens, naming both."""
    info = json.loads((DATA / "meta" / "info.json").read_text())
    root = copy_dataset(tmp_path, info={"features": {**info["features"],
                                                     "state.wrench": feature}})
    with pytest.raises(DatasetError, match=r"info\.json: feature 'state\.wrench' must be a "
                                           r"mapping with a dtype \(text\) and a shape \(a "
                                           r"list of positive integers\)"):
        LeRobotDataset(root)
