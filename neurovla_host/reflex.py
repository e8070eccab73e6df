"""Withdrawal-reflex latency: from a wrench spike's onset to the first action moving away.

The paper claims a withdrawal reflex under 20 ms (REFERENCE section 1). Measured here on a
trajectory in simulated time:

1. **Spike onset.** The contact force is compared with its own recent past: the baseline
   at row ``t`` is the mean force over the ``baseline_s`` seconds before ``t``. The onset
   is the first row whose force departs from that baseline by more than ``threshold``
   newtons (Euclidean norm of the 3-d difference). A later spike counts as a new contact
   once the departure has fallen below half the threshold and ``refractory_s`` has passed.
2. **Contact normal.** The unit direction of that departure at the onset row: the force
   the obstacle adds on the hand points away from the obstacle. A known normal (from the
   simulator's contact frame, say) can be given instead.
3. **Response.** The first action at or after the onset whose commanded displacement has a
   component along the normal above ``min_away`` (in the action's units), i.e. the first
   command that moves away from the obstacle rather than into it.

The latency is the response's time minus the onset's time. Wrench rows and action rows may
run at different rates (``action_times``); the controller's and the accelerator's own
compute time are not in a recording and are for the caller to add.

Bad input (mismatched lengths, non-increasing times, non-finite values, a non-positive
threshold) raises :class:`~spinal_hw.errors.InputError` naming the argument.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spinal_hw.errors import InputError

__all__ = ["ReflexResult", "dataset_reflexes", "reflex_latencies", "spike_onsets"]


@dataclass(frozen=True)
class ReflexResult:
    """One contact and the reflex to it.

    Attributes
    ----------
    onset_index : int
        Wrench row of the spike onset.
    onset_time : float
        Its time, seconds.
    normal : ndarray
        ``[3]`` unit contact normal (pointing away from the obstacle).
    peak_force : float
        Largest departure from the baseline within ``refractory_s`` after the onset, N.
    response_index : int or None
        Action row of the first withdrawal; ``None`` when none follows.
    response_time : float or None
        Its time, seconds.
    """

    onset_index: int
    onset_time: float
    normal: np.ndarray
    peak_force: float
    response_index: int | None
    response_time: float | None

    @property
    def latency_s(self) -> float | None:
        """Response time minus onset time; ``None`` without a withdrawal."""
        if self.response_time is None:
            return None
        return self.response_time - self.onset_time

    @property
    def latency_ms(self) -> float | None:
        s = self.latency_s
        return None if s is None else 1000.0 * s


def _times(name: str, t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or not len(t):
        raise InputError(f"{name} must be a non-empty 1-d array, not shape {list(t.shape)}")
    if not np.isfinite(t).all():
        raise InputError(f"{name} has non-finite values")
    if (np.diff(t) <= 0).any():
        raise InputError(f"{name} must be strictly increasing (row "
                         f"{int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1} is not)")
    return t


def _rows(name: str, x: np.ndarray, rows: int, width: int) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != rows or x.shape[1] < width:
        raise InputError(f"{name} must be [{rows}, >= {width}] (one row per time), not "
                         f"{list(x.shape)}")
    if not np.isfinite(x[:, :width]).all():
        raise InputError(f"{name} has non-finite values")
    return x[:, :width]


def _departure(times: np.ndarray, force: np.ndarray, baseline_s: float) -> np.ndarray:
    """Force minus the mean over the preceding ``baseline_s`` (rows before the first: none)."""
    csum = np.vstack([np.zeros((1, 3)), np.cumsum(force, axis=0)])
    start = np.searchsorted(times, times - baseline_s, side="left")
    end = np.arange(len(times))
    count = (end - start)[:, None]
    mean = np.where(count > 0, (csum[end] - csum[start]) / np.maximum(count, 1), force)
    return force - mean


def spike_onsets(times: np.ndarray, wrench: np.ndarray, threshold: float = 4.0,
                 baseline_s: float = 0.05, refractory_s: float = 0.25
                 ) -> list[tuple[int, np.ndarray, float]]:
    """Onsets of force spikes (module docstring, step 1 and 2).

    Parameters
    ----------
    times : ndarray
        ``[T]`` seconds, strictly increasing.
    wrench : ndarray
        ``[T, >= 3]``: force first (N); further columns (torque) are ignored.
    threshold : float
        Departure from the baseline that makes a spike, N.
    baseline_s : float
        Length of the baseline window before each row, seconds.
    refractory_s : float
        Shortest time between two onsets, seconds.

    Returns
    -------
    list of (int, ndarray, float)
        ``(row, unit normal [3], peak departure N)`` per spike, in time order.
    """
    times = _times("times", times)
    force = _rows("wrench", wrench, len(times), 3)
    if not threshold > 0 or not baseline_s > 0 or refractory_s < 0:
        raise InputError(f"threshold and baseline_s must be positive and refractory_s "
                         f"non-negative, not {threshold}, {baseline_s}, {refractory_s}")
    dev = _departure(times, force, baseline_s)
    size = np.linalg.norm(dev, axis=1)
    onsets = []
    quiet_since_last = True
    last = -np.inf
    for t in range(len(times)):
        if size[t] < 0.5 * threshold:
            quiet_since_last = True
        if size[t] > threshold and quiet_since_last and times[t] - last >= refractory_s:
            window = (times >= times[t]) & (times < times[t] + max(refractory_s, 1e-12))
            onsets.append((t, dev[t] / size[t], float(size[window].max())))
            last = times[t]
            quiet_since_last = False
    return onsets


def reflex_latencies(times: np.ndarray, wrench: np.ndarray, action_delta: np.ndarray,
                     action_times: np.ndarray | None = None, normal: np.ndarray | None = None,
                     threshold: float = 4.0, baseline_s: float = 0.05,
                     refractory_s: float = 0.25, min_away: float = 0.0,
                     ) -> list[ReflexResult]:
    """Every contact spike in a trajectory and the latency of the withdrawal from it.

    Parameters
    ----------
    times, wrench, threshold, baseline_s, refractory_s
        As in :func:`spike_onsets`.
    action_delta : ndarray
        ``[A, >= 3]``: the commanded displacement per action (delta eef position first).
    action_times : ndarray, optional
        ``[A]`` seconds of the actions; default ``times`` (one action per wrench row).
    normal : ndarray, optional
        ``[3]`` known contact normal (pointing away from the obstacle), used for every
        spike instead of the measured direction.
    min_away : float
        Smallest component along the normal that counts as moving away.

    Returns
    -------
    list of ReflexResult
        One per spike, in time order (empty without a spike).
    """
    times = _times("times", times)
    a_times = times if action_times is None else _times("action_times", action_times)
    delta = _rows("action_delta", action_delta, len(a_times), 3)
    given = None
    if normal is not None:
        given = np.asarray(normal, dtype=np.float64).reshape(-1)
        if given.shape != (3,) or not np.isfinite(given).all() or \
                not np.linalg.norm(given) > 0:
            raise InputError(f"normal must be a finite non-zero 3-vector, not {normal!r}")
        given = given / np.linalg.norm(given)
    results = []
    for row, measured, peak in spike_onsets(times, wrench, threshold, baseline_s, refractory_s):
        n = measured if given is None else given
        t0 = float(times[row])
        # actions issued before the spike was sensed cannot be responses to it
        later = np.flatnonzero((a_times >= t0) & (delta @ n > min_away))
        j = int(later[0]) if len(later) else None
        results.append(ReflexResult(row, t0, n, peak, j,
                                    None if j is None else float(a_times[j])))
    return results


def dataset_reflexes(dataset, episode: int, **options) -> list[ReflexResult]:
    """:func:`reflex_latencies` on one episode of a recorded dataset.

    Reads ``timestamp``, ``state.wrench`` and ``action.delta_eef_position`` (a missing one
    raises :class:`~spinal_hw.errors.DatasetError` naming the file and column).
    """
    cols = dataset.read_columns(episode, ["timestamp", "state.wrench",
                                          "action.delta_eef_position"])
    # float32 timestamps: rebuild exact times from the row index and the fps
    times = np.arange(len(cols["timestamp"]), dtype=np.float64) / dataset.fps
    return reflex_latencies(times, cols["state.wrench"], cols["action.delta_eef_position"],
                            **options)
