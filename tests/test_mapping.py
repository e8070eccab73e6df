"""The mapping of the shared recordings' columns to the policy's state and action vectors:
matching, zero-filled channels, the quaternion transform, q99 normalisation, the frame index
and one-line errors naming the mapping, the file and the field."""

from __future__ import annotations

import json

import av
import numpy as np
import pytest

from neurovla_host.lerobot import LeRobotDataset
from neurovla_host.mapping import PolicyDataset, load_mapping, match_mapping
from spinal_hw.errors import ConfigError, DatasetError

from .test_lerobot import DATA, MAPPING, copy_dataset, parquet


@pytest.fixture(scope="module")
def ds():
    return LeRobotDataset(DATA)


@pytest.fixture(scope="module")
def policy(ds):
    return PolicyDataset(ds)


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


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "0.1", None, {"a": 1.0}])
def test_statistics_that_are_not_finite_numbers_name_stats_json_and_column(tmp_path, value):
    """A NaN q01 made every normalised action NaN: `policy-latents` wrote NaN latents and
    `smoothness` printed nan, both exit 0; a string was an internal error."""
    def spoil(stats):
        stats["action.delta_eef_position"]["q01"][1] = value

    root = copy_dataset(tmp_path, stats=spoil)
    with pytest.raises(DatasetError, match=r"stats\.json: q01 of column "
                                           r"'action\.delta_eef_position' must be finite "
                                           r"numbers"):
        PolicyDataset(root)


@pytest.mark.parametrize("column, value", [("state.eef_position", float("nan")),
                                           ("action.delta_eef_rotation", float("-inf"))])
def test_a_non_finite_value_in_a_used_column_names_the_file_column_and_row(tmp_path, column,
                                                                          value):
    """A NaN state went into the policy: `policy-latents` wrote NaN latents, `train` and
    `smoothness` ran on, all exit 0."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = copy_dataset(tmp_path)
    path = root / "data/chunk-000/episode_000000.parquet"
    table = pq.read_table(path)
    rows = table.column(column).to_pylist()
    rows[5] = [rows[5][0], value, *rows[5][2:]]
    i = table.column_names.index(column)
    pq.write_table(table.set_column(i, column, pa.array(rows, table.schema.field(column).type)),
                   path)
    with pytest.raises(DatasetError, match=rf"episode_000000\.parquet: column '{column}' "
                                           rf"holds NaN or Inf \(row 5\)"):
        PolicyDataset(root).episode(0)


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
