"""The LeRobot v2.1 reader and the dataset -> policy-vector mapping, on the shared recordings."""

from __future__ import annotations

import json
import shutil

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from neurovla_host.lerobot import (
    LeRobotDataset,
    PolicyDataset,
    load_mapping,
    match_mapping,
)
from spinal_hw.errors import ConfigError, DatasetError

from .conftest import ROOT, SHARED

DATA = SHARED / "data" / "neurovla_sim_pick_place"
MAPPING = ROOT / "configs" / "mappings" / "neurovla_sim_pick_place.yaml"


@pytest.fixture(scope="module")
def ds():
    return LeRobotDataset(DATA)


@pytest.fixture(scope="module")
def policy(ds):
    return PolicyDataset(ds)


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


def test_mapping_is_picked_from_the_features_and_the_missing_wrench_is_reported(policy):
    assert policy.mapping.name == "neurovla_sim_pick_place"
    assert policy.missing_channels == ("state.wrench",)
    assert (policy.state_dim, policy.action_dim) == (14, 7)
    assert policy.state_names[8:] == [f"wrench[{i}]" for i in range(6)]
    ep = policy.episode(3)
    assert ep.missing_channels == ("state.wrench",)
    assert ep.states.shape == (446, 14) and ep.states.dtype == np.float32
    assert (ep.states[:, 8:] == 0).all()
    assert ep.task.startswith("Move the vintage polaroid")


def test_state_vector_holds_the_named_columns(policy):
    ep = policy.episode(0)
    ref = parquet(0, "state.eef_position", "state.gripper_width", "state.eef_quaternion")
    np.testing.assert_allclose(ep.states[:, :3], ref["state.eef_position"], rtol=1e-6)
    np.testing.assert_allclose(ep.states[:, 6:8], ref["state.gripper_width"][:, :2],
                               rtol=1e-6)
    # axis-angle rotates like the recorded quaternion (Rodrigues vs quaternion matrix)
    for row in (0, 150, 300):
        w, x, y, z = ref["state.eef_quaternion"][row]
        from_q = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                           [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                           [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        v = ep.states[row, 3:6].astype(np.float64)
        angle = np.linalg.norm(v)
        k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / angle
        rodrigues = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        np.testing.assert_allclose(rodrigues, from_q, atol=1e-5)


def test_actions_are_q99_normalised_from_stats_with_the_gripper_raw(policy):
    ep = policy.episode(1)
    stats = json.loads((DATA / "meta" / "stats.json").read_text())
    ref = parquet(1, "action.delta_eef_position", "action.delta_eef_rotation",
                  "action.gripper_close")
    raw = np.concatenate([ref["action.delta_eef_position"], ref["action.delta_eef_rotation"]],
                         axis=1)
    low = np.array(stats["action.delta_eef_position"]["q01"]
                   + stats["action.delta_eef_rotation"]["q01"])
    high = np.array(stats["action.delta_eef_position"]["q99"]
                    + stats["action.delta_eef_rotation"]["q99"])
    expected = np.clip(2 * (raw - low) / (high - low + 1e-8) - 1, -1, 1)
    np.testing.assert_allclose(ep.actions[:, :6], expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(ep.actions[:, 6], ref["action.gripper_close"][:, 0])
    assert set(np.unique(ep.actions[:, 6])) == {-1.0, 1.0}
    assert np.abs(ep.actions).max() <= 1.0 and np.abs(ep.actions[:, :6]).max() == 1.0
    inside = (np.abs(ep.actions[:, :6]) < 1).all(axis=1)
    np.testing.assert_allclose(policy.unnormalize_actions(ep.actions.astype(np.float64))[inside],
                               ep.raw_actions[inside], atol=1e-6)


def test_explicit_mapping_equals_the_matched_one(ds, policy):
    assert match_mapping(ds) == load_mapping(MAPPING) == policy.mapping
    explicit = PolicyDataset(DATA, MAPPING)
    np.testing.assert_array_equal(explicit.episode(2).states, policy.episode(2).states)


def test_mapping_with_an_unknown_field_is_a_config_error_naming_file_and_field(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(MAPPING.read_text().replace("size: 3, normalize: q99}",
                                                "size: 3, normalise: q99}", 1))
    with pytest.raises(ConfigError, match=r"m\.yaml: unknown field 'action\[0\]\.normalise'"):
        load_mapping(path)


def test_mapping_naming_an_unknown_column_names_mapping_and_column(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(MAPPING.read_text().replace("column: state.eef_position,",
                                                "column: state.eef_pos,"))
    with pytest.raises(DatasetError, match=r"m\.yaml: state channel 'eef_position' names "
                                           r"column 'state\.eef_pos', which is not a feature "
                                           r"of .*info\.json"):
        PolicyDataset(DATA, path)


def test_dataset_missing_a_required_column_names_the_parquet_and_column(tmp_path):
    root = copy_dataset(tmp_path, drop=["action.delta_eef_position"])
    policy = PolicyDataset(root)
    with pytest.raises(DatasetError, match=r"episode_000000\.parquet: missing column "
                                           r"'action\.delta_eef_position'"):
        policy.episode(0)


def test_dataset_no_mapping_fits_is_named(tmp_path):
    root = copy_dataset(tmp_path, info={"robot_type": "ur5"})
    with pytest.raises(DatasetError, match=r"info\.json: no mapping in .* matches this "
                                           r"dataset \(robot_type 'ur5'\)"):
        PolicyDataset(root)
    PolicyDataset(root, MAPPING)  # an explicit mapping still applies


def test_missing_statistics_name_stats_json_and_column(tmp_path):
    def drop(stats):
        del stats["action.delta_eef_rotation"]["q99"]

    root = copy_dataset(tmp_path, stats=drop)
    with pytest.raises(DatasetError, match=r"stats\.json: no q01/q99 statistics for column "
                                           r"'action\.delta_eef_rotation'"):
        PolicyDataset(root)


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


def test_a_mapping_that_is_not_utf8_or_repeats_a_key_is_named(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_bytes(MAPPING.read_bytes() + b"# caf\xe9\n")
    with pytest.raises(ConfigError, match=r"m\.yaml: mapping is not UTF-8 text \(byte 0xe9"):
        load_mapping(path)
    path.write_bytes(MAPPING.read_bytes() + b"camera: video.ego_view\ncamera: video.base\n")
    with pytest.raises(ConfigError, match=r"m\.yaml: mapping has a duplicate key 'camera'"):
        load_mapping(path)


def _decode_directly(path, indices):
    """Frames ``indices`` of an mp4 by PyAV alone: decode from the start, count frames."""
    wanted, found = set(indices), {}
    with av.open(str(path)) as container:
        for i, frame in enumerate(container.decode(video=0)):
            if i in wanted:
                found[i] = frame.to_ndarray(format="rgb24")
            if i >= max(wanted):
                break
    return found


@pytest.mark.parametrize("episode", [0, 2])
def test_frame_index_is_the_parquet_column_and_selects_that_decoded_frame(ds, policy, episode):
    ep = policy.episode(episode)
    column = parquet(episode, "frame_index")["frame_index"]
    np.testing.assert_array_equal(ep.frame_index, column)
    assert ep.frame_index.dtype == np.int64
    # The frame each row sees, from the reader, is PyAV's frame number frame_index[row].
    rows = [0, 1, 37]
    direct = _decode_directly(ds.video_path(episode, policy.mapping.camera),
                              [int(column[r]) for r in rows])
    got = ds.frames(episode, policy.mapping.camera, [int(ep.frame_index[r]) for r in rows])
    for k, row in enumerate(rows):
        np.testing.assert_array_equal(got[k], direct[int(column[row])])
    # Neighbouring frames differ, so an index one off could not pass unseen.
    assert not np.array_equal(direct[int(column[0])], direct[int(column[1])])
