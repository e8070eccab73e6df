"""Recorded trajectories: a LeRobot v2.1 reader and the mapping to the policy's vectors.

:class:`LeRobotDataset` reads the v2.1 layout (``meta/info.json``, ``meta/tasks.jsonl``,
``meta/episodes.jsonl``, ``meta/stats.json``, one parquet file per episode, one mp4 per
episode and camera): it lists episodes, returns an episode's numeric columns as arrays and
its task instruction, and decodes video frames on demand with PyAV.

A :class:`DatasetMapping` (YAML, ``configs/mappings/*.yaml``) names which columns make up
the policy's state vector and its action vector, in order. :class:`PolicyDataset` applies
one to a dataset: the mapping is given or picked by :func:`match_mapping` from the
dataset's ``meta/info.json`` features. Channels the dataset lacks are zero-filled when the
mapping marks them ``required: false`` and are reported in ``missing_channels``. Actions
are normalised with the dataset's ``meta/stats.json`` by the upstream (OpenVLA-style) q99
rule, channel by channel as the mapping says (``normalize: q99``: delta eef position and
rotation; the gripper stays raw)::

    a_norm = clip(2 (a - q01) / (q99 - q01 + 1e-8) - 1, -1, 1)

States are not normalised (upstream feeds the cerebellum raw state).

``info.json``'s ``fps`` is the time base of every later figure (control period, reflex
latencies, video frame lookup), so each episode's ``timestamp`` column is checked against it
when read (:meth:`LeRobotDataset.check_timebase`, :data:`FPS_TOLERANCE`).

Every problem with the input (a missing file or column, a statistic absent from
``stats.json``, an unreadable video, a mapping naming an unknown column, an ``fps`` the
timestamps contradict, a meta file that is not UTF-8) raises
:class:`~spinal_hw.errors.DatasetError` with a one-line message naming the file and column;
a malformed mapping file raises :class:`~spinal_hw.errors.ConfigError`, as any config does.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from spinal_hw.config import read_yaml
from spinal_hw.errors import ConfigError, DatasetError, InputError, one_line

from .rotations import quat_wxyz_to_axis_angle

__all__ = [
    "MAPPINGS_DIR",
    "ChannelSpec",
    "DatasetMapping",
    "EpisodeInfo",
    "LeRobotDataset",
    "PolicyDataset",
    "PolicyEpisode",
    "check_dataset_dims",
    "load_mapping",
    "match_mapping",
]

MAPPINGS_DIR = Path(__file__).resolve().parents[1] / "configs" / "mappings"
Q99_EPS = 1e-8
#: Largest relative disagreement between ``info.json``'s ``fps`` and the rate of the recorded
#: ``timestamp`` column (``1 / median step``). Anything within it is accepted silently:
#: float32 timestamps never give the nominal rate exactly (the sample's 200 Hz read as
#: 199.995 Hz), and a rate 1 % off moves a latency or reflex figure by at most 1 %.
FPS_TOLERANCE = 0.01


def _read_text(path: Path) -> str:
    """The UTF-8 text of ``path`` (JSON and JSON Lines are UTF-8 by definition)."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DatasetError(f"{path}: cannot read ({err.strerror})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise DatasetError(f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset "
                           f"{err.start})") from None


def _read_json(path: Path) -> Any:
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise DatasetError(f"{path}: not valid JSON at line {err.lineno}") from None


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    lines = _read_text(path).splitlines()
    rows = []
    for n, line in enumerate(lines, 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                raise DatasetError(f"{path}: line {n} is not valid JSON") from None
    return rows


@dataclass(frozen=True)
class EpisodeInfo:
    """One row of ``meta/episodes.jsonl``: index, frame count and task instructions."""

    index: int
    length: int
    tasks: tuple[str, ...]


class LeRobotDataset:
    """A LeRobot v2.1 dataset on disk (read only).

    Parameters
    ----------
    root : str or Path
        The dataset folder (holding ``meta/``, ``data/``, ``videos/``).

    Attributes
    ----------
    info : dict
        ``meta/info.json``.
    features : dict
        ``info["features"]``: column name -> ``{"dtype", "shape", ...}``.
    fps : float
        Frames per second of the recording; each episode's ``timestamp`` column is checked
        against it when read (:meth:`check_timebase`).
    camera_keys : list of str
        Features of dtype ``video`` (e.g. ``video.ego_view``).
    episodes : list of EpisodeInfo
        In ``episodes.jsonl`` order.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.info_path = self.root / "meta" / "info.json"
        self.info = _read_json(self.info_path)
        if not isinstance(self.info, dict) or not isinstance(self.info.get("features"), dict):
            raise DatasetError(f"{self.info_path}: no 'features' mapping")
        version = str(self.info.get("codebase_version", ""))
        if not version.startswith("v2."):
            raise DatasetError(f"{self.info_path}: codebase_version {version!r} is not a "
                               f"LeRobot v2.x layout")
        for key in ("data_path", "fps"):
            if key not in self.info:
                raise DatasetError(f"{self.info_path}: missing field '{key}'")
        self.features: dict[str, dict[str, Any]] = self.info["features"]
        fps = self.info["fps"]
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0:
            raise DatasetError(f"{self.info_path}: field 'fps' must be a positive number, "
                               f"not {fps!r}")
        self.fps = float(fps)
        self.robot_type = self.info.get("robot_type")
        self.chunks_size = int(self.info.get("chunks_size", 1000))
        self.camera_keys = [k for k, v in self.features.items() if v.get("dtype") == "video"]
        path = self.root / "meta" / "episodes.jsonl"
        self.episodes = []
        for row in _read_jsonl(path):
            try:
                self.episodes.append(EpisodeInfo(int(row["episode_index"]), int(row["length"]),
                                                 tuple(row.get("tasks", ()))))
            except (KeyError, TypeError, ValueError):
                raise DatasetError(f"{path}: episode row without episode_index and length: "
                                   f"{str(row)[:80]}") from None
        self._by_index = {e.index: e for e in self.episodes}
        self._timebase_checked: set[int] = set()

    @cached_property
    def stats(self) -> dict[str, dict[str, list]]:
        """``meta/stats.json``: column -> ``{"mean", "std", "min", "max", "q01", "q99"}``."""
        return _read_json(self.stats_path)

    @property
    def stats_path(self) -> Path:
        return self.root / "meta" / "stats.json"

    def episode_info(self, episode: int) -> EpisodeInfo:
        """The :class:`EpisodeInfo` of episode index ``episode``."""
        try:
            return self._by_index[episode]
        except KeyError:
            raise DatasetError(f"{self.root / 'meta' / 'episodes.jsonl'}: no episode "
                               f"{episode} (have {sorted(self._by_index)})") from None

    def task(self, episode: int) -> str:
        """The episode's (first) task instruction."""
        info = self.episode_info(episode)
        if not info.tasks:
            raise DatasetError(f"{self.root / 'meta' / 'episodes.jsonl'}: episode {episode} "
                               f"has no task")
        return info.tasks[0]

    def _chunk(self, episode: int) -> int:
        return episode // self.chunks_size

    def data_path(self, episode: int) -> Path:
        """The episode's parquet file."""
        self.episode_info(episode)
        return self.root / self.info["data_path"].format(episode_chunk=self._chunk(episode),
                                                         episode_index=episode)

    def video_path(self, episode: int, camera: str) -> Path:
        """The episode's mp4 file for ``camera`` (a ``video`` feature key)."""
        self.episode_info(episode)
        if camera not in self.camera_keys:
            raise DatasetError(f"{self.info_path}: no camera feature '{camera}' (have "
                               f"{self.camera_keys})")
        template = self.info.get("video_path")
        if not template:
            raise DatasetError(f"{self.info_path}: missing field 'video_path'")
        return self.root / template.format(episode_chunk=self._chunk(episode),
                                           video_key=camera, episode_index=episode)

    def read_columns(self, episode: int, columns: Iterable[str] | None = None
                     ) -> dict[str, np.ndarray]:
        """Numeric columns of one episode.

        Parameters
        ----------
        episode : int
            Episode index.
        columns : iterable of str, optional
            Column names; default every numeric (non-video, non-binary) feature.

        Returns
        -------
        dict of str to ndarray
            ``[T, n]`` for a fixed-length list column (``float64`` here), ``[T]`` for a
            scalar column, in the parquet's own dtype.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        if columns is None:
            columns = [k for k, v in self.features.items()
                       if v.get("dtype") not in ("video", "image", "binary", "string")]
        columns = list(columns)
        path = self.data_path(episode)
        try:
            schema = pq.read_schema(path)
        except (OSError, pa.ArrowException) as err:
            raise DatasetError(f"{path}: cannot read parquet ({one_line(err)})") from None
        for name in columns:
            if name not in schema.names:
                raise DatasetError(f"{path}: missing column '{name}'")
        try:
            table = pq.read_table(path, columns=columns)
        except (OSError, pa.ArrowException) as err:
            raise DatasetError(f"{path}: cannot read parquet ({one_line(err)})") from None
        arrays = {name: _column_array(table.column(name), path, name) for name in columns}
        if "timestamp" in arrays:
            self.check_timebase(episode, arrays["timestamp"])
        return arrays

    def check_timebase(self, episode: int, timestamps: np.ndarray) -> None:
        """Refuse an ``fps`` the episode's recorded ``timestamps`` contradict.

        The recorded rate is ``1 / median(diff(timestamps))`` (the median ignores the odd
        dropped or repeated frame). It must lie within :data:`FPS_TOLERANCE` of ``fps``:
        ``fps`` is the time base of the control period, the reflex latencies and the video
        frame lookup, so a wrong one would silently rescale all of them.

        Raises
        ------
        DatasetError
            The timestamps do not increase, or give a rate more than 1 % from ``fps``.
        """
        if episode in self._timebase_checked:
            return
        t = np.asarray(timestamps, dtype=np.float64).reshape(-1)
        if len(t) >= 2:
            path = self.data_path(episode)
            step = float(np.median(np.diff(t)))
            if not step > 0 or not np.isfinite(step):
                raise DatasetError(f"{path}: column 'timestamp' does not increase (median "
                                   f"step {step:g} s)")
            rate = 1.0 / step
            if abs(rate - self.fps) > FPS_TOLERANCE * self.fps:
                raise DatasetError(
                    f"{self.info_path}: field 'fps' is {self.fps:g} Hz but the timestamps of "
                    f"{path.name} advance at {rate:.4g} Hz (median step {step * 1e3:.4g} ms), "
                    f"more than {FPS_TOLERANCE:.0%} apart")
        self._timebase_checked.add(episode)

    def frames(self, episode: int, camera: str, indices: Sequence[int]) -> np.ndarray:
        """Decode video frames ``[N, H, W, 3]`` uint8 RGB, frame indices as in the parquet.

        Frame ``i`` is the one shown at ``i / fps`` s; the decoder seeks to the keyframe
        before the first requested frame and decodes forward once.
        """
        import av

        path = self.video_path(episode, camera)
        wanted = sorted(set(int(i) for i in indices))
        if not wanted:
            return np.zeros((0, 0, 0, 3), dtype=np.uint8)
        if wanted[0] < 0:
            raise DatasetError(f"{path}: frame index {wanted[0]} is negative")
        found: dict[int, np.ndarray] = {}
        half = 0.5 / self.fps
        try:
            with av.open(str(path)) as container:
                if not container.streams.video:
                    raise DatasetError(f"{path}: no video stream for camera '{camera}'")
                stream = container.streams.video[0]
                start = wanted[0] / self.fps
                if start > 0:
                    container.seek(int(start / stream.time_base), stream=stream,
                                   backward=True, any_frame=False)
                pos = 0
                for frame in container.decode(stream):
                    t = frame.time
                    # targets already passed are not in the video: reported below
                    while pos < len(wanted) and t > wanted[pos] / self.fps + half:
                        pos += 1
                    if pos < len(wanted) and abs(t - wanted[pos] / self.fps) <= half:
                        image = frame.to_ndarray(format="rgb24")
                        while pos < len(wanted) and abs(t - wanted[pos] / self.fps) <= half:
                            found[wanted[pos]] = image
                            pos += 1
                    if pos == len(wanted):
                        break
        except DatasetError:
            raise
        except (OSError, av.FFmpegError) as err:
            raise DatasetError(f"{path}: cannot decode video for camera '{camera}' "
                               f"({one_line(err)})") from None
        missing = [i for i in wanted if i not in found]
        if missing:
            raise DatasetError(f"{path}: no frame {missing[0]} in the video of camera "
                               f"'{camera}'")
        return np.stack([found[int(i)] for i in indices])

    def frame(self, episode: int, camera: str, index: int) -> np.ndarray:
        """One decoded frame ``[H, W, 3]`` uint8 RGB; see :meth:`frames`."""
        return self.frames(episode, camera, [index])[0]


def _column_array(column, path: Path, name: str) -> np.ndarray:
    import pyarrow as pa

    arr = column.combine_chunks()
    if arr.null_count:
        raise DatasetError(f"{path}: column '{name}' has {arr.null_count} missing values")
    if pa.types.is_list(arr.type) or pa.types.is_large_list(arr.type) or \
            pa.types.is_fixed_size_list(arr.type):
        lengths = np.asarray(arr.value_lengths())
        if len(lengths) and (lengths != lengths[0]).any():
            raise DatasetError(f"{path}: column '{name}' has rows of different lengths")
        width = int(lengths[0]) if len(lengths) else 0
        return np.asarray(arr.flatten()).reshape(len(arr), width)
    return np.asarray(arr)


# ----------------------------------------------------------------------------------------
# mapping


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
                q01 = np.asarray(entry["q01"], dtype=np.float64).reshape(-1)
                q99 = np.asarray(entry["q99"], dtype=np.float64).reshape(-1)
                if c.indices is not None:
                    if max(c.indices) >= min(len(q01), len(q99)):
                        raise DatasetError(f"{self.dataset.stats_path}: q01/q99 of column "
                                           f"'{c.column}' have too few elements")
                    q01, q99 = q01[list(c.indices)], q99[list(c.indices)]
                if len(q01) != c.size or len(q99) != c.size:
                    raise DatasetError(f"{self.dataset.stats_path}: q01/q99 of column "
                                       f"'{c.column}' have {len(q01)} elements, not {c.size}")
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
    mapping's state or action width differs from the config's."""
    mapping = dataset.mapping
    for what, channels, width, key in (
            ("state", mapping.state, config.policy.state_dim, "policy.state_dim"),
            ("action", mapping.action, config.network.d_out, "network.d_out")):
        have = sum(c.size for c in channels)
        if have != width:
            columns = ", ".join(c.column for c in channels)
            raise InputError(f"{dataset.dataset.info_path}: the {what} columns {columns} "
                             f"give {have} elements (mapping {Path(mapping.source).name}), "
                             f"but {config_source} field '{key}' is {width}")
