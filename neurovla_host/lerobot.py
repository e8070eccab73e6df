"""Recorded trajectories: a reader of LeRobot v2.1 datasets.

:class:`LeRobotDataset` reads the v2.1 layout (``meta/info.json``, ``meta/tasks.jsonl``,
``meta/episodes.jsonl``, ``meta/stats.json``, one parquet file per episode, one mp4 per
episode and camera): it lists episodes, returns an episode's numeric columns as arrays and
its task instruction, and decodes video frames on demand with PyAV. Which columns make up
the policy's state and action vectors is :mod:`neurovla_host.mapping`'s business.

``info.json``'s ``fps`` is the time base of every later figure (control period, reflex
latencies, video frame lookup), so each episode's ``timestamp`` column is checked against it
when read (:meth:`LeRobotDataset.check_timebase`, :data:`FPS_TOLERANCE`).

Every problem with the input (a missing file or column, an unreadable video, an ``fps`` the
timestamps contradict, a meta file that is not UTF-8) raises
:class:`~spinal_hw.errors.DatasetError` with a one-line message naming the file and column.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from spinal_hw.config import file_kind, read_capped
from spinal_hw.errors import DatasetError, one_line

__all__ = ["FPS_TOLERANCE", "EpisodeInfo", "LeRobotDataset"]

#: Largest relative disagreement between ``info.json``'s ``fps`` and the rate of the recorded
#: ``timestamp`` column (``1 / median step``). Anything within it is accepted silently:
#: float32 timestamps never give the nominal rate exactly (the sample's 200 Hz read as
#: 199.995 Hz), and a rate 1 % off moves a latency or reflex figure by at most 1 %.
FPS_TOLERANCE = 0.01


#: The most bytes a metadata file is read to: a LeRobot dataset's ``episodes.jsonl`` of
#: 100,000 episodes is about 10 MiB; a link to ``/dev/zero`` was read until memory ran out.
MAX_META_BYTES = 64 << 20


def _read_text(path: Path) -> str:
    """The UTF-8 text of ``path`` (JSON and JSON Lines are UTF-8 by definition), read as every
    text input is (:func:`spinal_hw.config.read_capped`: a FIFO that nothing writes is
    refused, not waited on forever)."""
    try:
        raw = read_capped(path, MAX_META_BYTES)
    except OSError as err:
        raise DatasetError(f"{path}: cannot read ({err.strerror})") from None
    if len(raw) > MAX_META_BYTES:
        raise DatasetError(f"{path}: larger than {MAX_META_BYTES >> 20} MiB, not a dataset's "
                           "metadata (JSON)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise DatasetError(f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset "
                           f"{err.start})") from None


def _check_seekable(path: Path, what: str) -> None:
    """Refuse an episode's parquet or video that is there but no regular file: their readers
    seek in them, and a FIFO was opened and waited on forever."""
    kind = file_kind(path)
    if kind is not None:
        raise DatasetError(f"{path}: {what} ({kind}, expected a regular file)")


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


def _episode_row(path: Path, n: int, row: Any) -> EpisodeInfo:
    """Row ``n`` of ``meta/episodes.jsonl``, its types checked: int() truncated an index of
    0.7 to episode 0 and took true for 1, tuple() split a task given as one string into its
    letters (the policy read the task "P"), and a task that was no string ended in exit 3."""
    if not isinstance(row, dict) or "episode_index" not in row or "length" not in row:
        raise DatasetError(f"{path}: episode row without episode_index and length: "
                           f"{str(row)[:80]}")
    for key in ("episode_index", "length"):
        value = row[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise DatasetError(f"{path}: row {n}: {key} must be a non-negative integer, not "
                               f"{json.dumps(value)[:40]}")
    tasks = row.get("tasks", [])
    if not isinstance(tasks, list) or not all(isinstance(t, str) for t in tasks):
        raise DatasetError(f"{path}: row {n}: tasks must be a list of instructions (text), "
                           f"not {json.dumps(tasks)[:60]}")
    return EpisodeInfo(row["episode_index"], row["length"], tuple(tasks))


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
        for name, feature in self.features.items():
            # Read as mappings (the video columns, each column's width) from here on.
            shape = feature.get("shape") if isinstance(feature, dict) else None
            if not (isinstance(feature, dict) and isinstance(feature.get("dtype"), str)
                    and isinstance(shape, list)
                    and all(type(n) is int and n > 0 for n in shape)):
                raise DatasetError(f"{self.info_path}: feature '{name}' must be a mapping "
                                   f"with a dtype (text) and a shape (a list of positive "
                                   f"integers), not {str(feature)[:60]}")
        fps = self.info["fps"]
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0:
            raise DatasetError(f"{self.info_path}: field 'fps' must be a positive number, "
                               f"not {fps!r}")
        self.fps = float(fps)
        self.robot_type = self.info.get("robot_type")
        chunks = self.info.get("chunks_size", 1000)
        # Episode files are found by episode // chunks_size: 0 divided by zero, and int()
        # would quietly truncate 2.5 or take true for 1.
        if isinstance(chunks, bool) or not isinstance(chunks, int) or chunks < 1:
            raise DatasetError(f"{self.info_path}: field 'chunks_size' must be a positive "
                               f"integer, not {chunks!r}")
        self.chunks_size = chunks
        self.camera_keys = [k for k, v in self.features.items() if v.get("dtype") == "video"]
        path = self.root / "meta" / "episodes.jsonl"
        self.episodes = []
        for n, row in enumerate(_read_jsonl(path), 1):
            self.episodes.append(_episode_row(path, n, row))
        if not self.episodes:
            # Every reader replays, samples or lists its episodes: none would end in an empty
            # batch far from here (max() of no episode).
            raise DatasetError(f"{path}: lists no episode (expected one JSON row per episode, "
                               "with episode_index and length)")
        seen: set[int] = set()
        for e in self.episodes:
            if e.index in seen:
                # It was replayed twice by default, and refused as given twice to --episodes,
                # which the user had not given.
                raise DatasetError(f"{path}: episode {e.index} is listed twice (one row per "
                                   "episode)")
            seen.add(e.index)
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
        _check_seekable(path, "cannot read parquet")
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
        _check_seekable(path, f"cannot decode video for camera '{camera}'")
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
