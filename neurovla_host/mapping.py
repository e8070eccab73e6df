"""The mapping of a recorded dataset's columns to the policy's state and action vectors.

A :class:`DatasetMapping` (YAML, ``configs/mappings/*.yaml``) names which columns make up
the policy's state vector and its action vector, in order. :class:`PolicyDataset` applies
one to a dataset (:class:`~neurovla_host.lerobot.LeRobotDataset`): the mapping is given or
picked by :func:`match_mapping` from the dataset's ``meta/info.json`` features. Channels the
dataset lacks are zero-filled when the mapping marks them ``required: false`` and are
reported in ``missing_channels``. Actions are normalised with the dataset's
``meta/stats.json`` by the upstream (OpenVLA-style) q99 rule, channel by channel as the
mapping says (``normalize: q99``: delta eef position and rotation; the gripper stays raw)::

    a_norm = clip(2 (a - q01) / (q99 - q01 + 1e-8) - 1, -1, 1)

States are not normalised (upstream feeds the cerebellum raw state). A channel's
``transform: quat_wxyz_to_axis_angle`` turns a (w, x, y, z) quaternion column into an
axis-angle vector (:func:`neurovla_host.rotations.quat_wxyz_to_axis_angle`).

A problem with the dataset as the mapping reads it (a mapping naming an unknown column, a
column of the wrong width, a statistic absent from ``stats.json``) raises
:class:`~spinal_hw.errors.DatasetError` with a one-line message naming the file and column;
a malformed mapping file raises :class:`~spinal_hw.errors.ConfigError`, as any config does.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from spinal_hw import paths
from spinal_hw.config import read_yaml
from spinal_hw.errors import ConfigError, DatasetError, InputError

from .lerobot import LeRobotDataset
from .rotations import quat_wxyz_to_axis_angle

__all__ = [
    "MAPPINGS_DIR",
    "ChannelSpec",
    "DatasetMapping",
    "PolicyDataset",
    "PolicyEpisode",
    "check_dataset_dims",
    "load_mapping",
    "mapping_from_dict",
    "match_mapping",
]

MAPPINGS_DIR = paths.MAPPINGS_DIR
Q99_EPS = 1e-8
_NORMALIZE = ("none", "q99")
_TRANSFORMS = {"none": None, "quat_wxyz_to_axis_angle": 3}


@dataclass(frozen=True)
class ChannelSpec:
    """One named channel of the state or action vector.

    Attributes
    ----------
    name : str
        Channel name (reported in ``missing_channels``).
    column : str
        Dataset column (a feature of ``meta/info.json``).
    size : int
        Width of the channel in the policy vector.
    indices : tuple of int or None
        Elements of the column to take (before ``transform``); ``None``: all.
    required : bool
        A dataset without the column is an error (true) or the channel is zero-filled and
        reported (false).
    normalize : {"none", "q99"}
        q99 normalisation from ``meta/stats.json`` (module docstring).
    transform : {"none", "quat_wxyz_to_axis_angle"}
        Applied after ``indices``: a (w, x, y, z) quaternion becomes an axis-angle vector.
    """

    name: str
    column: str
    size: int
    indices: tuple[int, ...] | None = None
    required: bool = True
    normalize: str = "none"
    transform: str = "none"


@dataclass(frozen=True)
class DatasetMapping:
    """Dataset columns -> the policy's state and action vectors; see the module docstring.

    Attributes
    ----------
    name : str
        Mapping name.
    state, action : tuple of ChannelSpec
        Channels in vector order.
    robot_type : str or None
        Matches only datasets of this ``info.json`` ``robot_type``.
    match_features : tuple of str
        Features a dataset must have to match (besides the required channels' columns).
    camera : str or None
        Default camera key for the images.
    source : str
        Where the mapping came from (named in messages).
    """

    name: str
    state: tuple[ChannelSpec, ...]
    action: tuple[ChannelSpec, ...]
    robot_type: str | None = None
    match_features: tuple[str, ...] = ()
    camera: str | None = None
    source: str = "<mapping>"

    @property
    def state_dim(self) -> int:
        return sum(c.size for c in self.state)

    @property
    def action_dim(self) -> int:
        return sum(c.size for c in self.action)

    def required_columns(self) -> set[str]:
        return {c.column for c in (*self.state, *self.action) if c.required}

    def matches(self, features: Iterable[str], robot_type: str | None) -> bool:
        """True when a dataset with these features and robot type can use this mapping."""
        have = set(features)
        if self.robot_type is not None and robot_type != self.robot_type:
            return False
        return (set(self.match_features) | self.required_columns()) <= have


_MAPPING_FIELDS = {"name", "state", "action", "match", "camera"}
_MATCH_FIELDS = {"robot_type", "features"}


def _channel(source: str, where: str, data: Any) -> ChannelSpec:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where} must be a mapping, not {data!r}")
    allowed = {f.name for f in fields(ChannelSpec)}
    extra = sorted(set(data) - allowed)
    if extra:
        raise ConfigError(f"{source}: unknown field '{where}.{extra[0]}' (expected one of "
                          f"{sorted(allowed)})")
    for key in ("name", "column", "size"):
        if key not in data:
            raise ConfigError(f"{source}: {where} needs a '{key}'")
    for key in ("name", "column"):
        if not isinstance(data[key], str) or not data[key]:
            raise ConfigError(f"{source}: {where}.{key} must be a non-empty string")
    size = data["size"]
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ConfigError(f"{source}: {where}.size must be a positive integer, not {size!r}")
    indices = data.get("indices")
    if indices is not None:
        if not isinstance(indices, list) or not indices or not all(
                isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in indices):
            raise ConfigError(f"{source}: {where}.indices must be a list of non-negative "
                              f"integers, not {indices!r}")
        indices = tuple(indices)
    required = data.get("required", True)
    if not isinstance(required, bool):
        raise ConfigError(f"{source}: {where}.required must be true or false")
    normalize = data.get("normalize", "none")
    if normalize not in _NORMALIZE:
        raise ConfigError(f"{source}: {where}.normalize must be one of {list(_NORMALIZE)}, "
                          f"not {normalize!r}")
    transform = data.get("transform", "none")
    if transform not in _TRANSFORMS:
        raise ConfigError(f"{source}: {where}.transform must be one of "
                          f"{list(_TRANSFORMS)}, not {transform!r}")
    if _TRANSFORMS[transform] is not None and size != _TRANSFORMS[transform]:
        raise ConfigError(f"{source}: {where}.size must be {_TRANSFORMS[transform]} with "
                          f"transform {transform}")
    return ChannelSpec(data["name"], data["column"], size, indices, required, normalize,
                       transform)


def mapping_from_dict(data: Any, source: str) -> DatasetMapping:
    """Build a :class:`DatasetMapping` from parsed YAML, naming ``source`` in every error."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping, not {data!r}")
    extra = sorted(set(data) - _MAPPING_FIELDS)
    if extra:
        raise ConfigError(f"{source}: unknown field '{extra[0]}' (expected one of "
                          f"{sorted(_MAPPING_FIELDS)})")
    name = data.get("name", Path(source).stem)
    sections = {}
    for section in ("state", "action"):
        items = data.get(section)
        if not isinstance(items, list) or not items:
            raise ConfigError(f"{source}: '{section}' must be a non-empty list of channels")
        sections[section] = tuple(_channel(source, f"{section}[{i}]", item)
                                  for i, item in enumerate(items))
        names = [c.name for c in sections[section]]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ConfigError(f"{source}: {section} channel name '{dupes[0]}' is used twice")
    match = data.get("match") or {}
    if not isinstance(match, dict):
        raise ConfigError(f"{source}: 'match' must be a mapping, not {match!r}")
    extra = sorted(set(match) - _MATCH_FIELDS)
    if extra:
        raise ConfigError(f"{source}: unknown field 'match.{extra[0]}' (expected one of "
                          f"{sorted(_MATCH_FIELDS)})")
    features = match.get("features", [])
    if not isinstance(features, list) or not all(isinstance(f, str) for f in features):
        raise ConfigError(f"{source}: match.features must be a list of column names")
    camera = data.get("camera")
    if camera is not None and not isinstance(camera, str):
        raise ConfigError(f"{source}: camera must be a string, not {camera!r}")
    return DatasetMapping(str(name), sections["state"], sections["action"],
                          match.get("robot_type"), tuple(features), camera, source)


def load_mapping(path: str | Path) -> DatasetMapping:
    """Load and validate a mapping YAML file."""
    return mapping_from_dict(read_yaml(path, "mapping"), str(path))


def match_mapping(dataset: LeRobotDataset, directory: str | Path | None = None
                  ) -> DatasetMapping:
    """The one mapping in ``directory`` (default ``configs/mappings``) that fits ``dataset``.

    A mapping fits when the dataset's ``robot_type`` equals its ``match.robot_type`` (if
    set) and the dataset's features include its ``match.features`` and every required
    channel's column.
    """
    directory = Path(directory) if directory is not None else MAPPINGS_DIR
    candidates = [load_mapping(p) for p in sorted(directory.glob("*.yaml"))]
    fits = [m for m in candidates if m.matches(dataset.features, dataset.robot_type)]
    if not fits:
        raise DatasetError(f"{dataset.info_path}: no mapping in {directory} matches this "
                           f"dataset (robot_type {dataset.robot_type!r}); give one explicitly")
    if len(fits) > 1:
        raise DatasetError(f"{dataset.info_path}: several mappings match ("
                           f"{', '.join(Path(m.source).name for m in fits)}); give one "
                           f"explicitly")
    return fits[0]


@dataclass
class PolicyEpisode:
    """One episode as the policy sees it.

    Attributes
    ----------
    index : int
        Episode index.
    task : str
        Instruction.
    states : ndarray
        ``[T, state_dim]`` float32, raw units, zero in missing channels.
    actions : ndarray
        ``[T, action_dim]`` float32, normalised (q99 channels in [-1, 1]).
    raw_actions : ndarray
        ``[T, action_dim]`` float64, before normalisation.
    frame_index : ndarray
        ``[T]`` int64: the video frame of each row.
    missing_channels : tuple of str
        ``"state.<name>"`` / ``"action.<name>"`` channels that were zero-filled.
    """

    index: int
    task: str
    states: np.ndarray
    actions: np.ndarray
    raw_actions: np.ndarray
    frame_index: np.ndarray
    missing_channels: tuple[str, ...] = field(default=())


class PolicyDataset:
    """A :class:`LeRobotDataset` seen through a :class:`DatasetMapping`.

    Parameters
    ----------
    dataset : LeRobotDataset or path
    mapping : DatasetMapping, path or None
        Explicit mapping (object or YAML file); ``None`` picks one with
        :func:`match_mapping`.
    mappings_dir : path, optional
        Where :func:`match_mapping` looks (default ``configs/mappings``).

    Attributes
    ----------
    missing_channels : tuple of str
        Optional channels this dataset lacks, zero-filled: ``"state.wrench"``, ...
    state_names, action_names : list of str
        One name per vector element, e.g. ``"eef_position[0]"``.
    """

    def __init__(self, dataset: LeRobotDataset | str | Path,
                 mapping: DatasetMapping | str | Path | None = None,
                 mappings_dir: str | Path | None = None):
        self.dataset = ds = dataset if isinstance(dataset, LeRobotDataset) else \
            LeRobotDataset(dataset)
        if mapping is None:
            mapping = match_mapping(ds, mappings_dir)
        elif not isinstance(mapping, DatasetMapping):
            mapping = load_mapping(mapping)
        self.mapping = mapping
        missing = []
        for section, channels in (("state", mapping.state), ("action", mapping.action)):
            for c in channels:
                if c.column not in ds.features:
                    if c.required:
                        raise DatasetError(
                            f"{mapping.source}: {section} channel '{c.name}' names column "
                            f"'{c.column}', which is not a feature of {ds.info_path}")
                    missing.append(f"{section}.{c.name}")
                    continue
                self._check_width(section, c)
        self.missing_channels = tuple(missing)
        self._low, self._high, self._mask = self._action_bounds()
        self.state_names = _element_names(mapping.state)
        self.action_names = _element_names(mapping.action)

    @property
    def state_dim(self) -> int:
        return self.mapping.state_dim

    @property
    def action_dim(self) -> int:
        return self.mapping.action_dim

    def _check_width(self, section: str, c: ChannelSpec) -> None:
        shape = self.dataset.features[c.column].get("shape") or [1]
        n = int(np.prod(shape))
        if c.indices is not None and max(c.indices) >= n:
            raise DatasetError(f"{self.mapping.source}: {section} channel '{c.name}' takes "
                               f"element {max(c.indices)} of column '{c.column}', which has "
                               f"{n} in {self.dataset.info_path}")
        taken = len(c.indices) if c.indices is not None else n
        width = _TRANSFORMS[c.transform] if c.transform != "none" else taken
        if c.transform == "quat_wxyz_to_axis_angle" and taken != 4:
            raise DatasetError(f"{self.mapping.source}: {section} channel '{c.name}': column "
                               f"'{c.column}' gives {taken} elements, a quaternion needs 4")
        if width != c.size:
            raise DatasetError(f"{self.mapping.source}: {section} channel '{c.name}' has size "
                               f"{c.size} but column '{c.column}' gives {width}")

    def _statistic(self, entry: dict, key: str, column: str) -> np.ndarray:
        """``entry[key]`` as a float vector: a number or a (nested) list of finite numbers.
        A NaN bound would make every normalised action NaN, and numpy would take a string
        such as ``"0.1"`` for a number."""
        values = entry[key]
        flat = []
        stack = [values]
        while stack:
            v = stack.pop()
            if isinstance(v, list):
                stack.extend(reversed(v))
            else:
                flat.append(v)
        if not flat or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               and math.isfinite(v) for v in flat):
            raise DatasetError(f"{self.dataset.stats_path}: {key} of column '{column}' must "
                               f"be finite numbers, not {values!r}")
        return np.asarray(flat, dtype=np.float64)

    def _action_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        low, high, mask = [], [], []
        stats = None
        for c in self.mapping.action:
            if c.normalize == "q99" and c.column in self.dataset.features:
                if stats is None:
                    stats = self.dataset.stats
                entry = stats.get(c.column) if isinstance(stats, dict) else None
                if not isinstance(entry, dict) or "q01" not in entry or "q99" not in entry:
                    raise DatasetError(f"{self.dataset.stats_path}: no q01/q99 statistics for "
                                       f"column '{c.column}'")
                q01, q99 = (self._statistic(entry, key, c.column) for key in ("q01", "q99"))
                if c.indices is not None:
                    if max(c.indices) >= min(len(q01), len(q99)):
                        raise DatasetError(f"{self.dataset.stats_path}: q01/q99 of column "
                                           f"'{c.column}' have too few elements")
                    q01, q99 = q01[list(c.indices)], q99[list(c.indices)]
                if len(q01) != c.size or len(q99) != c.size:
                    raise DatasetError(f"{self.dataset.stats_path}: q01/q99 of column "
                                       f"'{c.column}' have {len(q01)} elements, not {c.size}")
                # q01 above q99 flipped the sign of every normalised action, exit 0; a range
                # past float64 made them NaN, with numpy's warnings on five lines.
                with np.errstate(over="ignore", invalid="ignore"):
                    bad = ~(q01 <= q99) | ~np.isfinite(q99 - q01)
                if bad.any():
                    i = int(np.argmax(bad))
                    raise DatasetError(f"{self.dataset.stats_path}: q01/q99 of column "
                                       f"'{c.column}' must be an ordered, finite range, not "
                                       f"[{q01[i]:g}, {q99[i]:g}] (element {i})")
                low.append(q01)
                high.append(q99)
                mask.append(np.ones(c.size, dtype=bool))
            else:
                low.append(np.zeros(c.size))
                high.append(np.zeros(c.size))
                mask.append(np.zeros(c.size, dtype=bool))
        return np.concatenate(low), np.concatenate(high), np.concatenate(mask)

    def normalize_actions(self, raw: np.ndarray) -> np.ndarray:
        """q99 normalisation of the ``normalize: q99`` elements; the others pass through."""
        raw = np.asarray(raw, dtype=np.float64)
        scaled = 2.0 * (raw - self._low) / (self._high - self._low + Q99_EPS) - 1.0
        return np.where(self._mask, np.clip(scaled, -1.0, 1.0), raw)

    def unnormalize_actions(self, norm: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`normalize_actions` (exact inside the clip range)."""
        norm = np.asarray(norm, dtype=np.float64)
        raw = 0.5 * (norm + 1.0) * (self._high - self._low + Q99_EPS) + self._low
        return np.where(self._mask, raw, norm)

    def _vector(self, channels: Sequence[ChannelSpec], arrays: dict[str, np.ndarray],
                rows: int) -> np.ndarray:
        parts = []
        for c in channels:
            if c.column not in arrays:
                parts.append(np.zeros((rows, c.size)))
                continue
            x = arrays[c.column].reshape(rows, -1).astype(np.float64)
            if c.indices is not None:
                x = x[:, list(c.indices)]
            if c.transform == "quat_wxyz_to_axis_angle":
                x = quat_wxyz_to_axis_angle(x)
            parts.append(x)
        return np.concatenate(parts, axis=1)

    def episode(self, index: int) -> PolicyEpisode:
        """Episode ``index`` as state and action vectors (see :class:`PolicyEpisode`)."""
        ds = self.dataset
        # The timestamps are read only to check the dataset's fps against them
        # (LeRobotDataset.check_timebase): every later time figure is computed from fps.
        timing = {"timestamp"} if "timestamp" in ds.features else set()
        columns = sorted({c.column for c in (*self.mapping.state, *self.mapping.action)
                          if c.column in ds.features} | {"frame_index"} | timing)
        arrays = ds.read_columns(index, columns)
        for name in columns:
            # A NaN state or action would flow on into latents, losses and figures.
            bad = ~np.isfinite(arrays[name]) if arrays[name].dtype.kind == "f" else None
            if bad is not None and bad.any():
                raise DatasetError(f"{ds.data_path(index)}: column '{name}' holds NaN or Inf "
                                   f"(row {int(np.argwhere(bad)[0][0])}); expected finite "
                                   f"numbers")
        rows = len(arrays["frame_index"])
        states = self._vector(self.mapping.state, arrays, rows)
        raw = self._vector(self.mapping.action, arrays, rows)
        return PolicyEpisode(index, ds.task(index), states.astype(np.float32),
                             self.normalize_actions(raw).astype(np.float32), raw,
                             arrays["frame_index"].astype(np.int64), self.missing_channels)


def _element_names(channels: Sequence[ChannelSpec]) -> list[str]:
    return [f"{c.name}[{i}]" if c.size > 1 else c.name for c in channels for i in range(c.size)]


def check_dataset_dims(dataset: PolicyDataset, config, config_source: str) -> None:
    """Raise :class:`InputError` naming the dataset's columns and the config field when the
    mapping's state or action width differs from the config's, and naming the mapping when
    its camera is none of the dataset's (the policy's cortex reads its frames)."""
    mapping = dataset.mapping
    cameras = dataset.dataset.camera_keys
    if mapping.camera not in cameras:
        # Found only when the first frame was decoded, and named as a fault of info.json
        # ("no camera feature 'None'" for a mapping without one).
        said = "gives no field 'camera'" if mapping.camera is None else \
            f"camera {mapping.camera!r} is not a camera feature of {dataset.dataset.info_path}"
        raise InputError(f"{mapping.source}: {said} (the policy reads the frames of one of "
                         f"{cameras})")
    for what, channels, width, key in (
            ("state", mapping.state, config.policy.state_dim, "policy.state_dim"),
            ("action", mapping.action, config.network.d_out, "network.d_out")):
        have = sum(c.size for c in channels)
        if have != width:
            columns = ", ".join(c.column for c in channels)
            raise InputError(f"{dataset.dataset.info_path}: the {what} columns {columns} "
                             f"give {have} elements (mapping {Path(mapping.source).name}), "
                             f"but {config_source} field '{key}' is {width}")
