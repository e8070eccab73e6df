"""Record scripted pick-and-place episodes of the simulated arm as a LeRobot v2.1 dataset.

:func:`record_dataset` runs :class:`~neurovla_host.robot_sim.ArmSim` with its
:class:`~neurovla_host.expert.ScriptedExpert` and writes the v2.1 layout that
:class:`~neurovla_host.lerobot.LeRobotDataset` (and LeRobot's own tools) read:

* ``meta/info.json`` (features with dtype, shape and names; ``fps``; ``data_path`` and
  ``video_path`` templates; ``codebase_version`` ``"v2.1"``), ``meta/episodes.jsonl``
  (instruction, length, and this recorder's extras: ``obstacle``, ``success``,
  ``reflex_events``), ``meta/tasks.jsonl``, ``meta/stats.json`` (mean, std, min, max, q01,
  q99 of every feature over all rows), ``meta/episodes_stats.jsonl`` (the same per
  episode, with ``count``) and ``meta/modality.json``;
* ``data/chunk-000/episode_00000N.parquet``: one row per control step at
  :data:`~neurovla_host.robot_sim.CONTROL_HZ` (200 Hz);
* ``videos/chunk-000/video.front_view/episode_00000N.mp4``: H.264, one video frame per
  row. The camera renders every :data:`RENDER_EVERY` rows (20 Hz) and its image is held
  in between, as a slower camera's last frame is.

Rows. Row ``t`` holds the observation at ``t / fps`` s and the action the expert took
then. ``action.delta_eef_position`` / ``action.delta_eef_rotation`` are the increments of
the commanded TCP pose over that step (metres; axis-angle radians of
``R_cmd[t+1] R_cmd[t]^T``, base frame), ``action.gripper_close`` is +1 (close) or -1
(open); replaying them through the same IK and servos reproduces the episode. The absolute
command (``action.eef_position``, ``action.eef_quaternion``) and the joint targets the IK
made of it (``action.joints``) are recorded too. ``state.wrench`` is the external wrench
on the hand, base frame, hand weight removed (:mod:`neurovla_host.robot_sim`).
``annotation.obstacle_contact`` is the simulator's ground truth (1 while the obstacle
touches the robot or the cube), for evaluating reflexes, not for a policy's input.

Episodes. Episode ``i`` of seed ``s`` draws its layout from
``numpy.random.default_rng([s, i])``, so it is the same whatever the episode count; odd
episodes have the obstacle across the carrying path. Same seed, same numbers: the physics,
IK and expert are deterministic, the camera renders on one thread (``LP_NUM_THREADS=0``
for Mesa's llvmpipe, :mod:`neurovla_host.robot_sim`) and the video is encoded
single-threaded. Yet once two processes wrote the same frames (the image statistics byte for
byte) to videos whose bytes differed, decoded up to 7 levels apart; the cause is not
established, and ``tests/test_recorder.py`` holds the videos to within 16 levels, every
other file byte for byte.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from spinal_hw import paths
from spinal_hw.errors import InputError
from spinal_hw.fsutil import atomic_directory, check_output_dir

from .expert import ScriptedExpert
from .robot_sim import CONTROL_HZ, ArmSim, sample_scene
from .rotations import matrix_to_axis_angle, matrix_to_quat_wxyz

__all__ = [
    "CAMERA",
    "CODEBASE_VERSION",
    "DEFAULT_SAMPLE",
    "MAX_SECONDS",
    "RENDER_EVERY",
    "ROBOT_TYPE",
    "EpisodeRecording",
    "feature_stats",
    "record_dataset",
    "record_episode",
]

CODEBASE_VERSION = "v2.1"
ROBOT_TYPE = "spinal_arm7"
CAMERA = "video.front_view"
FPS = CONTROL_HZ
RENDER_EVERY = 10
MAX_SECONDS = 15.0
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
VIDEO_CODEC = "libx264"
#: The committed sample (``make sample`` regenerates it with the seed and count below).
DEFAULT_SAMPLE = paths.SAMPLE
SAMPLE_EPISODES = 8
SAMPLE_SEED = 0

_XYZ = ["x", "y", "z"]
_WXYZ = ["w", "x", "y", "z"]
_JOINTS = [f"j{i}" for i in range(1, 8)]
_FINGERS = ["finger_left", "finger_right"]

#: Float columns of a row: name -> element names (the shape is their count).
FLOAT_FEATURES: dict[str, list[str]] = {
    "state.joints": _JOINTS,
    "state.joints_velocity": _JOINTS,
    "state.eef_position": _XYZ,
    "state.eef_quaternion": _WXYZ,
    "state.gripper_width": _FINGERS,
    "state.gripper_velocity": _FINGERS,
    "state.wrench": ["fx", "fy", "fz", "tx", "ty", "tz"],
    "action.delta_eef_position": _XYZ,
    "action.delta_eef_rotation": ["rx", "ry", "rz"],
    "action.gripper_close": ["close"],
    "action.eef_position": _XYZ,
    "action.eef_quaternion": _WXYZ,
    "action.joints": _JOINTS,
}
#: Scalar columns after the float ones, with their parquet/numpy dtype.
SCALAR_FEATURES: dict[str, str] = {
    "annotation.obstacle_contact": "int64",
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}


@dataclass
class EpisodeRecording:
    """One recorded episode before it is written.

    Attributes
    ----------
    index : int
        Episode index.
    task : str
        The language instruction.
    columns : dict of str to ndarray
        Every :data:`FLOAT_FEATURES` column ``[T, n]`` float64 and
        ``annotation.obstacle_contact`` ``[T]`` int64.
    frames : list of ndarray
        The rendered images ``[H, W, 3]`` uint8, one per :data:`RENDER_EVERY` rows.
    obstacle, success : bool
        Whether the obstacle was there; whether the cube ended on the pad, released.
    reflex_events : list of dict
        The expert's withdrawals: ``time`` (s), ``phase``, ``normal`` (unit, base frame).
    """

    index: int
    task: str
    columns: dict[str, np.ndarray]
    frames: list[np.ndarray]
    obstacle: bool
    success: bool
    reflex_events: list[dict] = field(default_factory=list)

    @property
    def length(self) -> int:
        return len(self.columns["annotation.obstacle_contact"])

    def frame_of_row(self, row: int) -> np.ndarray:
        """The image shown at ``row`` (the last render at or before it)."""
        return self.frames[row // RENDER_EVERY]


def record_episode(sim: ArmSim, seed: int, index: int, max_steps: int | None = None
                   ) -> EpisodeRecording:
    """Run episode ``index`` of ``seed`` to the expert's end (or ``max_steps`` rows)."""
    scene = sample_scene(np.random.default_rng([seed, index]), obstacle=index % 2 == 1)
    sim.reset(scene)
    obs = sim.observe()
    expert = ScriptedExpert(scene, obs.eef_position, obs.eef_rotation)
    limit = int(MAX_SECONDS * FPS) if max_steps is None else int(max_steps)
    rows: dict[str, list] = {name: [] for name in FLOAT_FEATURES}
    contact: list[int] = []
    frames: list[np.ndarray] = []
    p_prev, r_prev = expert.position.copy(), expert.rotation.copy()
    for t in range(limit):
        obs = sim.observe()
        if t % RENDER_EVERY == 0 and sim.image_size:
            frames.append(sim.render())
        position, rotation, grip = expert.act(obs)
        sim.step(position, rotation, grip)
        values = {
            "state.joints": obs.joints,
            "state.joints_velocity": obs.joints_velocity,
            "state.eef_position": obs.eef_position,
            "state.eef_quaternion": obs.eef_quaternion,
            "state.gripper_width": obs.gripper,
            "state.gripper_velocity": obs.gripper_velocity,
            "state.wrench": obs.wrench,
            "action.delta_eef_position": position - p_prev,
            "action.delta_eef_rotation": matrix_to_axis_angle(rotation @ r_prev.T),
            "action.gripper_close": np.array([grip]),
            "action.eef_position": position,
            "action.eef_quaternion": matrix_to_quat_wxyz(rotation),
            "action.joints": sim.q_cmd,
        }
        for name, value in values.items():
            rows[name].append(np.array(value, dtype=np.float64))
        contact.append(int(obs.obstacle_contact))
        p_prev, r_prev = position, rotation
        if expert.done:
            break
    cube = sim.cube_position()
    success = bool(math.hypot(cube[0] - scene.pad_xy[0], cube[1] - scene.pad_xy[1]) < 0.03
                   and cube[2] < 0.03 and expert.done)
    columns = {name: np.stack(v) for name, v in rows.items()}
    columns["annotation.obstacle_contact"] = np.array(contact, dtype=np.int64)
    return EpisodeRecording(index, scene.instruction, columns, frames, scene.obstacle, success,
                            expert.events)


# ----------------------------------------------------------------------------------------
# statistics


def feature_stats(values: np.ndarray) -> dict[str, list]:
    """mean, std, min, max, q01, q99 of ``values`` ``[N]`` or ``[N, n]``, per element."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    q01, q99 = np.quantile(x, [0.01, 0.99], axis=0)
    return {"mean": x.mean(0).tolist(), "std": x.std(0).tolist(), "min": x.min(0).tolist(),
            "max": x.max(0).tolist(), "q01": q01.tolist(), "q99": q99.tolist()}


def _image_stats(hist: np.ndarray) -> dict[str, list]:
    """Per-channel stats in [0, 1] (LeRobot's ``[3, 1, 1]`` shape) from 256-bin histograms."""
    levels = np.arange(256, dtype=np.float64) / 255.0
    out: dict[str, list] = {k: [] for k in ("mean", "std", "min", "max", "q01", "q99")}
    for h in hist.astype(np.float64):
        n = h.sum()
        mean = float((h * levels).sum() / n)
        cdf = np.cumsum(h) / n
        nz = np.flatnonzero(h)
        values = {"mean": mean,
                  "std": math.sqrt(max(float((h * (levels - mean) ** 2).sum() / n), 0.0)),
                  "min": float(levels[nz[0]]), "max": float(levels[nz[-1]]),
                  "q01": float(levels[np.searchsorted(cdf, 0.01)]),
                  "q99": float(levels[np.searchsorted(cdf, 0.99)])}
        for k, v in values.items():
            out[k].append([[v]])
    return out


def _episode_hist(rec: EpisodeRecording) -> np.ndarray:
    """Pixel histograms ``[3, 256]`` over every row's frame (held frames count per row)."""
    hist = np.zeros((3, 256), dtype=np.int64)
    for k, image in enumerate(rec.frames):
        rows = min(RENDER_EVERY, rec.length - k * RENDER_EVERY)
        if rows <= 0:
            break
        for c in range(3):
            hist[c] += rows * np.bincount(image[..., c].ravel(), minlength=256)
    return hist


# ----------------------------------------------------------------------------------------
# writing


def _table(rec: EpisodeRecording, task_index: int, start: int):
    import pyarrow as pa

    n = rec.length
    arrays, names = [], []
    for name, elements in FLOAT_FEATURES.items():
        values = rec.columns[name]
        offsets = pa.array(np.arange(n + 1, dtype=np.int32) * len(elements))
        arrays.append(pa.ListArray.from_arrays(offsets, pa.array(values.ravel())))
        names.append(name)
    scalars = {
        "annotation.obstacle_contact": rec.columns["annotation.obstacle_contact"],
        "timestamp": (np.arange(n) / FPS).astype(np.float32),
        "frame_index": np.arange(n, dtype=np.int64),
        "episode_index": np.full(n, rec.index, dtype=np.int64),
        "index": start + np.arange(n, dtype=np.int64),
        "task_index": np.full(n, task_index, dtype=np.int64),
    }
    for name, values in scalars.items():
        arrays.append(pa.array(values))
        names.append(name)
    return pa.Table.from_arrays(arrays, names=names), scalars


def _write_video(path: Path, rec: EpisodeRecording) -> None:
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    size = rec.frames[0].shape[0]
    with av.open(str(path), "w", format="mp4") as container:
        stream = container.add_stream(VIDEO_CODEC, rate=FPS)
        stream.width = stream.height = size
        stream.pix_fmt = "yuv420p"
        stream.time_base = Fraction(1, FPS)
        # one thread: x264's frame threading would make the bytes depend on the scheduler
        stream.codec_context.thread_count = 1
        stream.options = {"crf": "20", "preset": "medium", "threads": "1"}
        for row in range(rec.length):
            frame = av.VideoFrame.from_ndarray(rec.frame_of_row(row), format="rgb24")
            frame.pts = row
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def _features(image_size: int) -> dict[str, Any]:
    feats: dict[str, Any] = {name: {"dtype": "float64", "shape": [len(el)], "names": el}
                             for name, el in FLOAT_FEATURES.items()}
    feats[CAMERA] = {
        "dtype": "video", "shape": [image_size, image_size, 3],
        "names": ["height", "width", "channels"],
        "info": {"video.height": image_size, "video.width": image_size,
                 "video.codec": "h264", "video.pix_fmt": "yuv420p",
                 "video.is_depth_map": False, "video.fps": FPS, "video.channels": 3,
                 "has_audio": False}}
    for name, dtype in SCALAR_FEATURES.items():
        feats[name] = {"dtype": dtype, "shape": [1], "names": None}
    return feats


def _modality() -> dict[str, Any]:
    groups: dict[str, Any] = {"state": {}, "action": {}}
    for name, el in FLOAT_FEATURES.items():
        section, key = name.split(".", 1)
        groups[section][key] = {"start": 0, "end": len(el), "original_key": name}
    groups["video"] = {CAMERA.split(".", 1)[1]: {"original_key": CAMERA}}
    groups["annotation"] = {"human.action.task_description": {"original_key": "task_index"},
                            "obstacle_contact": {"original_key": "annotation.obstacle_contact"}}
    return groups


def _jsonl(path: Path, rows: list[dict]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def _check_args(episodes: int, seed: int, max_steps: int | None, image_size: int) -> None:
    if isinstance(episodes, bool) or not isinstance(episodes, int) or \
            not 1 <= episodes <= CHUNKS_SIZE:
        raise InputError(f"--episodes must be an integer in [1, {CHUNKS_SIZE}], not "
                         f"{episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"--seed must be a non-negative integer, not {seed!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or
                                  not isinstance(max_steps, int) or max_steps < 1):
        raise InputError(f"--max-steps must be a positive integer, not {max_steps!r}")
    if isinstance(image_size, bool) or not isinstance(image_size, int) or \
            image_size < 16 or image_size > 256 or image_size % 2:
        raise InputError(f"--image-size must be an even integer in [16, 256], not "
                         f"{image_size!r}")


def _is_dataset(path: Path) -> bool:
    """Whether ``path`` is a dataset this recorder wrote: its ``meta/info.json`` has the
    ``recorder`` entry. Any LeRobot dataset has an ``info.json``; a real recording is not
    this command's output and is not replaced by a simulated one without ``force``."""
    try:
        info = json.loads((path / "meta" / "info.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(info, dict) and isinstance(info.get("recorder"), dict)


def record_dataset(out: str | Path, episodes: int = SAMPLE_EPISODES, seed: int = SAMPLE_SEED,
                   max_steps: int | None = None, image_size: int = 96,
                   progress: Callable[[EpisodeRecording], None] | None = None, *,
                   force: bool = False) -> dict[str, Any]:
    """Record ``episodes`` episodes and write them to ``out`` as a LeRobot v2.1 dataset.

    Parameters
    ----------
    out : str or Path
        Dataset folder. Written atomically: a previous dataset there is replaced only
        once the new one is complete; any other existing content is refused before the
        recording starts (see ``force``).
    episodes : int
        Episode count (odd indices have the obstacle).
    seed : int
        Layout seed; the same seed gives the same values.
    max_steps : int, optional
        Cut every episode after this many rows (default: the expert's end, at most
        :data:`MAX_SECONDS`).
    image_size : int
        Side of the square camera image, pixels.
    progress : callable, optional
        Called with each :class:`EpisodeRecording` once it is recorded.
    force : bool
        Replace an existing directory that is not a dataset (never a file).

    Returns
    -------
    dict
        ``meta/info.json``'s content plus ``episodes_meta`` (the ``episodes.jsonl`` rows).
    """
    import pyarrow.parquet as pq

    out = Path(out)
    _check_args(episodes, seed, max_steps, image_size)
    # Refused now rather than after minutes of recording; atomic_directory checks again.
    check_output_dir(out, owned=_is_dataset, force=force, what="a dataset")
    result: dict[str, Any] = {}

    def fill(tmp: Path) -> None:
        (tmp / "meta").mkdir()
        sim = ArmSim(image_size)
        try:
            recs = []
            for i in range(episodes):
                rec = record_episode(sim, seed, i, max_steps)
                recs.append(rec)
                if progress is not None:
                    progress(rec)
        finally:
            sim.close()
        tasks = sorted({r.task for r in recs})
        task_index = {t: k for k, t in enumerate(tasks)}
        start, all_cols, hist = 0, [], np.zeros((3, 256), dtype=np.int64)
        ep_rows, ep_stats = [], []
        for rec in recs:
            table, scalars = _table(rec, task_index[rec.task], start)
            chunk = rec.index // CHUNKS_SIZE
            path = tmp / DATA_PATH.format(episode_chunk=chunk, episode_index=rec.index)
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(table, path)
            _write_video(tmp / VIDEO_PATH.format(episode_chunk=chunk, video_key=CAMERA,
                                                 episode_index=rec.index), rec)
            cols = {**{k: rec.columns[k] for k in FLOAT_FEATURES}, **scalars}
            h = _episode_hist(rec)
            stats = {k: {**feature_stats(v), "count": [rec.length]} for k, v in cols.items()}
            stats[CAMERA] = {**_image_stats(h), "count": [rec.length]}
            ep_stats.append({"episode_index": rec.index, "stats": stats})
            ep_rows.append({"episode_index": rec.index, "tasks": [rec.task],
                            "length": rec.length, "obstacle": rec.obstacle,
                            "success": rec.success, "reflex_events": rec.reflex_events})
            all_cols.append(cols)
            hist += h
            start += rec.length
        stats = {k: feature_stats(np.concatenate([c[k] for c in all_cols]))
                 for k in all_cols[0]}
        stats[CAMERA] = _image_stats(hist)
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE,
            "total_episodes": episodes, "total_frames": start, "total_tasks": len(tasks),
            "total_videos": episodes, "total_chunks": (episodes - 1) // CHUNKS_SIZE + 1,
            "chunks_size": CHUNKS_SIZE, "fps": FPS, "splits": {"train": f"0:{episodes}"},
            "data_path": DATA_PATH, "video_path": VIDEO_PATH,
            "features": _features(image_size),
            "recorder": {"seed": seed, "episodes": episodes, "max_steps": max_steps,
                         "image_size": image_size, "render_every_rows": RENDER_EVERY,
                         "physics_hz": 1000, "video_codec": VIDEO_CODEC,
                         "command": _command(episodes, seed, max_steps, image_size)},
        }
        meta = tmp / "meta"
        (meta / "info.json").write_text(json.dumps(info, indent=4) + "\n")
        _jsonl(meta / "episodes.jsonl", ep_rows)
        _jsonl(meta / "tasks.jsonl", [{"task_index": k, "task": t} for t, k in
                                      task_index.items()])
        _jsonl(meta / "episodes_stats.jsonl", ep_stats)
        (meta / "stats.json").write_text(json.dumps(stats, indent=4) + "\n")
        (meta / "modality.json").write_text(json.dumps(_modality(), indent=4) + "\n")
        result.update(info, episodes_meta=ep_rows)

    atomic_directory(out, fill, owned=_is_dataset, force=force, what="a dataset")
    return result


def _command(episodes: int, seed: int, max_steps: int | None, image_size: int) -> str:
    parts = [f"spinal-hw record --out DIR --episodes {episodes} --seed {seed}"]
    if max_steps is not None:
        parts.append(f"--max-steps {max_steps}")
    if image_size != 96:
        parts.append(f"--image-size {image_size}")
    return " ".join(parts)


def print_progress(rec: EpisodeRecording) -> None:
    """One line per recorded episode on stderr."""
    events = ", ".join(f"{e['time'] * 1000:.0f} ms" for e in rec.reflex_events) or "none"
    print(f"episode {rec.index}: {rec.length} rows ({rec.length / FPS:.2f} s), obstacle "
          f"{'yes' if rec.obstacle else 'no'}, withdrawals at {events}, success "
          f"{'yes' if rec.success else 'no'}", file=sys.stderr)
