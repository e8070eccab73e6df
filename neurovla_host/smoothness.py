"""Smoothness of the commanded actions, with and without the cerebellum
(``spinal-hw smoothness``).

The policy is replayed open loop on recorded episodes (:mod:`neurovla_host.replay`): at
every control step it sees the recorded camera frame (the cortex every
``runtime.cortex_every`` steps, tokens held between) and the recorded state history, as in
:mod:`neurovla_host.runtime`, and commands the first action of its chunk. Each continuous
action element is a displacement per control step (the delta end-effector position and
rotation of the mapping, un-normalised); with ``dt`` the control period, the commanded
velocity is ``a_t / dt``, the acceleration its first difference over ``dt`` and the jerk
its second::

    acc_t  = (a_{t+1} - a_t) / dt^2
    jerk_t = (a_{t+2} - 2 a_{t+1} + a_t) / dt^3

The figures are the mean absolute values over steps and elements, per channel, within
episodes (never across an episode boundary). *Without the cerebellum* the Q-Former's tokens
go straight to the spinal SNN: no FiLM, one pass (the ablation of the paper's smoothness
claim, REFERENCE section 1: -75.6 % jerk). The recorded expert's own figures are given
beside them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from spinal_hw.config import Config
from spinal_hw.errors import InputError

from .mapping import PolicyDataset
from .policy import NeuroVLAPolicy
from .replay import PolicyData, predict, prepare_data

__all__ = ["channel_groups", "derivatives", "format_report", "measure", "smoothness"]


def derivatives(actions: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration ``[T-1, n]`` and jerk ``[T-2, n]`` of displacement-per-step commands
    ``actions [T, n]`` issued every ``dt`` seconds (module docstring)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2 or len(a) < 3:
        raise InputError(f"smoothness needs actions [T >= 3, n], not {list(a.shape)}")
    if not dt > 0:
        raise InputError(f"the control period must be positive, not {dt!r}")
    acc = np.diff(a / dt, axis=0) / dt
    return acc, np.diff(acc, axis=0) / dt


def smoothness(episodes: Sequence[np.ndarray], dt: float, groups: dict[str, list[int]]
               ) -> dict[str, dict[str, float]]:
    """Mean absolute acceleration and jerk per channel over ``episodes`` (each ``[T, n]``)."""
    accs, jerks = zip(*(derivatives(a, dt) for a in episodes), strict=True)
    acc, jerk = np.concatenate(accs), np.concatenate(jerks)
    return {name: {"acceleration": float(np.abs(acc[:, idx]).mean()),
                   "jerk": float(np.abs(jerk[:, idx]).mean())}
            for name, idx in groups.items()}


def channel_groups(dataset: PolicyDataset, names: Sequence[str] | None = None
                   ) -> dict[str, list[int]]:
    """Action element indices per channel; default the continuous (q99-normalised) channels,
    which leaves out the gripper's open/close command."""
    groups, start = {}, 0
    for c in dataset.mapping.action:
        groups[c.name] = list(range(start, start + c.size))
        start += c.size
    if names is None:
        return {c.name: groups[c.name] for c in dataset.mapping.action if c.normalize == "q99"}
    # The names are the --channels option's: the refusal names it, and the mapping only as
    # where the channels come from.
    if not names or not all(names):
        raise InputError(f"--channels must list action channels, comma-separated, not an "
                         f"empty name (the mapping {dataset.mapping.source} has "
                         f"{list(groups)})")
    bad = [n for n in names if n not in groups]
    if bad:
        raise InputError(f"--channels: no action channel {bad[0]!r} in the mapping "
                         f"{dataset.mapping.source} (it has {list(groups)})")
    return {n: groups[n] for n in names}


def _change(with_: dict[str, dict[str, float]], without: dict[str, dict[str, float]],
            key: str) -> dict[str, float | None]:
    return {name: (100.0 * (with_[name][key] - without[name][key]) / without[name][key]
                   if without[name][key] > 0 else None) for name in with_}


def measure(policy: NeuroVLAPolicy, dataset: PolicyDataset, episodes: Sequence[int],
            config: Config, channels: Sequence[str] | None = None,
            data: PolicyData | None = None) -> dict[str, Any]:
    """Smoothness of ``policy`` on ``episodes`` with and without the cerebellum.

    Returns
    -------
    dict
        ``with_cerebellum``, ``without_cerebellum``, ``recorded``: per channel
        ``{"acceleration", "jerk"}``; ``jerk_change_pct`` and ``acceleration_change_pct``:
        with against without (negative: the cerebellum smooths); ``dt_s``, ``episodes``.
    """
    groups = channel_groups(dataset, channels)
    hz = config.runtime.control_hz or dataset.dataset.fps
    dt = 1.0 / hz
    data = data or prepare_data(policy, dataset, episodes, config)
    runs: dict[str, list[np.ndarray]] = {"with_cerebellum": [], "without_cerebellum": [],
                                         "recorded": []}
    for ep in data.episodes:
        steps = np.arange(ep.steps)
        for key, cerebellum in (("with_cerebellum", True), ("without_cerebellum", False)):
            first = predict(policy, data, ep, steps, cerebellum=cerebellum)[-1][:, 0]
            runs[key].append(dataset.unnormalize_actions(first.numpy()))
        runs["recorded"].append(ep.raw_actions)
    report: dict[str, Any] = {"episodes": [ep.index for ep in data.episodes],
                              "steps": int(sum(ep.steps for ep in data.episodes)),
                              "control_hz": hz, "dt_s": dt, "channels": groups}
    for key, actions in runs.items():
        report[key] = smoothness(actions, dt, groups)
    report["jerk_change_pct"] = _change(report["with_cerebellum"],
                                        report["without_cerebellum"], "jerk")
    report["acceleration_change_pct"] = _change(report["with_cerebellum"],
                                                report["without_cerebellum"], "acceleration")
    return report


def format_report(report: dict[str, Any]) -> str:
    """A fixed-width table of :func:`measure`'s report."""
    lines = [f"episodes {report['episodes']}, {report['steps']} control steps at "
             f"{report['control_hz']:g} Hz; mean absolute commanded acceleration (per s^2) and "
             f"jerk (per s^3)",
             f"{'channel':<22}{'':<12}{'with':>12}{'without':>12}{'change':>11}{'recorded':>12}"]
    for name in report["channels"]:
        for key, unit in (("acceleration", "accel"), ("jerk", "jerk")):
            change = report[f"{key}_change_pct"][name]
            lines.append(f"{name:<22}{unit:<12}{report['with_cerebellum'][name][key]:>12.4g}"
                         f"{report['without_cerebellum'][name][key]:>12.4g}"
                         f"{'n/a' if change is None else f'{change:+.1f} %':>11}"
                         f"{report['recorded'][name][key]:>12.4g}")
    return "\n".join(lines)
