"""Reflex latency on synthetic trajectories with known answers, and on the recorded sample."""

from __future__ import annotations

import json

import numpy as np
import pytest

from neurovla_host.lerobot import LeRobotDataset
from neurovla_host.recorder import DEFAULT_SAMPLE
from neurovla_host.reflex import dataset_reflexes, reflex_latencies, spike_onsets
from spinal_hw.errors import DatasetError, InputError

from .conftest import SHARED

HZ = 200


def _trajectory(spike_row=80, response_row=83, normal=(0.0, 1.0, 0.0), peak=10.0):
    """1 s at 200 Hz: a held payload, one spike along ``normal``, approach then withdrawal."""
    t = np.arange(HZ) / HZ
    n = np.asarray(normal) / np.linalg.norm(normal)
    wrench = np.zeros((HZ, 6))
    wrench[:, 2] = -0.5
    wrench[spike_row:spike_row + 6, :3] += np.outer([0.6, 1.0, 1.0, 0.8, 0.5, 0.2], n) * peak
    delta = np.tile(-n * 1e-3, (HZ, 1))
    delta[response_row:] = n * 1e-3
    return t, wrench, delta


def test_latency_is_spike_onset_to_first_move_away():
    t, wrench, delta = _trajectory()
    (r,) = reflex_latencies(t, wrench, delta)
    assert r.onset_index == 80 and r.response_index == 83
    assert r.latency_ms == pytest.approx(15.0)
    np.testing.assert_allclose(r.normal, [0.0, 1.0, 0.0], atol=1e-12)
    assert 9.0 < r.peak_force <= 10.0


def test_onset_is_the_threshold_crossing_of_the_departure_from_baseline():
    t, wrench, delta = _trajectory(peak=5.0)
    # 0.6 * 5 = 3 N on the first row stays below a 4 N threshold: onset one row later
    (r,) = reflex_latencies(t, wrench, delta, threshold=4.0)
    assert r.onset_index == 81 and r.latency_ms == pytest.approx(10.0)
    assert reflex_latencies(t, wrench, delta, threshold=6.0) == []


def test_an_oblique_normal_is_measured_and_the_response_needs_its_component():
    normal = np.array([0.6, -0.8, 0.0])
    t, wrench, delta = _trajectory(normal=normal)
    sideways = np.array([0.8, 0.6, 0.0]) * 1e-3  # perpendicular to the normal
    delta[83:90] = sideways
    (r,) = reflex_latencies(t, wrench, delta, min_away=1e-4)
    np.testing.assert_allclose(r.normal, normal, atol=1e-12)
    assert r.response_index == 90 and r.latency_ms == pytest.approx(50.0)


def test_no_withdrawal_has_no_latency():
    t, wrench, delta = _trajectory()
    (r,) = reflex_latencies(t, wrench, -np.abs(delta) * [0, 1, 0])
    assert r.response_index is None and r.latency_s is None and r.latency_ms is None


def test_actions_before_the_onset_do_not_count():
    t, wrench, delta = _trajectory()
    delta[40:50] = [0.0, 1e-3, 0.0]  # an earlier move along +y, before any contact
    (r,) = reflex_latencies(t, wrench, delta)
    assert r.response_index == 83


def test_actions_at_their_own_rate():
    t, wrench, _ = _trajectory()
    a_t = np.arange(0.0, 1.0, 0.02)  # 50 Hz commands
    delta = np.tile([0.0, -1e-3, 0.0], (len(a_t), 1))
    delta[a_t >= 0.43] = [0.0, 1e-3, 0.0]
    (r,) = reflex_latencies(t, wrench, delta, action_times=a_t)
    assert r.response_time == pytest.approx(0.44) and r.latency_ms == pytest.approx(40.0)


def test_a_given_normal_overrides_the_measured_one():
    t, wrench, delta = _trajectory()
    (r,) = reflex_latencies(t, wrench, delta, normal=[0.0, -2.0, 0.0])
    np.testing.assert_allclose(r.normal, [0.0, -1.0, 0.0])
    assert r.response_index == 80  # moving -y is "away" from that normal at once


def test_two_contacts_give_two_results():
    t, wrench, delta = _trajectory()
    _, second, _ = _trajectory(spike_row=150)
    wrench[150:156] = second[150:156]
    delta[150:152] = [0.0, -1e-3, 0.0]
    onsets = spike_onsets(t, wrench)
    assert [o[0] for o in onsets] == [80, 150]
    results = reflex_latencies(t, wrench, delta)
    assert [r.response_index for r in results] == [83, 152]


@pytest.mark.parametrize("change, message", [
    (lambda t, w, d: (t[::-1], w, d), "times must be strictly increasing"),
    (lambda t, w, d: (t, w[:10], d), "wrench must be [200, >= 3]"),
    (lambda t, w, d: (t, w, d[:, :2]), "action_delta must be [200, >= 3]"),
    (lambda t, w, d: (t, np.where(w == 0, np.nan, w), d), "wrench has non-finite values"),
])
def test_bad_input_names_the_argument(change, message):
    args = change(*_trajectory())
    with pytest.raises(InputError, match=message.replace("[", r"\[")):
        reflex_latencies(*args)
    with pytest.raises(InputError, match="threshold"):
        reflex_latencies(*_trajectory(), threshold=0.0)


def test_sample_reflexes_match_the_experts_withdrawals():
    ds = LeRobotDataset(DEFAULT_SAMPLE)
    for line in (DEFAULT_SAMPLE / "meta/episodes.jsonl").read_text().splitlines():
        e = json.loads(line)
        results = dataset_reflexes(ds, e["episode_index"])
        if not e["obstacle"]:
            assert results == []
            continue
        first = results[0]
        assert first.onset_time == pytest.approx(e["reflex_events"][0]["time"])
        assert first.latency_ms is not None and first.latency_ms < 20.0


def test_dataset_without_a_wrench_column_is_refused(tmp_path):
    shared = SHARED / "data" / "neurovla_sim_pick_place"
    with pytest.raises(DatasetError, match=r"missing column 'state\.wrench'"):
        dataset_reflexes(LeRobotDataset(shared), 0)


# Known answers at the detector's edges, with the default 4 N threshold of both entry points.
# The departure at row t is force[t] minus the mean force of the rows in [t - baseline_s, t).

def _onsets(entry, t, wrench):
    """``(row, normal, peak)`` per onset, through ``spike_onsets`` or ``reflex_latencies``
    (whose own default threshold must be the same)."""
    if entry == "spike_onsets":
        return spike_onsets(t, wrench)
    still = np.zeros((len(t), 3))
    return [(r.onset_index, r.normal, r.peak_force) for r in reflex_latencies(t, wrench, still)]


ENTRIES = ["spike_onsets", "reflex_latencies"]


@pytest.mark.parametrize("entry", ENTRIES)
def test_a_ramp_of_one_newton_per_row_has_its_onset_at_row_8(entry):
    # 200 Hz, baseline 0.05 s = the 10 rows before; below row 10 every earlier row counts.
    # With force[t] = t the departure is t - mean(0..t-1) = (t + 1) / 2: 0, 1, 1.5, ..., so
    # row 7 departs by exactly 4.0 N (not above the threshold) and row 8 by 4.5 N.
    t = np.arange(40) / HZ
    wrench = np.zeros((40, 3))
    wrench[:, 0] = np.arange(40)
    ((row, normal, peak),) = _onsets(entry, t, wrench)
    assert row == 8
    np.testing.assert_array_equal(normal, [1.0, 0.0, 0.0])
    assert peak == 5.5  # the departure levels off at (10 + 1) / 2 from row 10 on


def _one_row_spike(size):
    t = np.arange(HZ) / HZ
    wrench = np.zeros((HZ, 3))
    wrench[100, 1] = size  # baseline all zeros: the departure at row 100 is `size` exactly
    return t, wrench


@pytest.mark.parametrize("entry", ENTRIES)
def test_a_spike_of_exactly_the_threshold_does_not_fire(entry):
    assert _onsets(entry, *_one_row_spike(4.0)) == []


@pytest.mark.parametrize("entry", ENTRIES)
def test_a_spike_one_ulp_above_the_threshold_fires(entry):
    assert [o[0] for o in _onsets(entry, *_one_row_spike(np.nextafter(4.0, 5.0)))] == [100]


def _step_departures(after_spike):
    """Force along x on a 256 Hz grid with a one-row baseline (exact binary times), so that
    each row's departure is ``force[t] - force[t - 1]``: 0, 0, 10, ``after_spike``, 10."""
    t = np.arange(5) / 256
    x = np.cumsum([0.0, 0.0, 10.0, after_spike, 10.0])
    wrench = np.zeros((5, 3))
    wrench[:, 0] = x
    return spike_onsets(t, wrench, baseline_s=1 / 256, refractory_s=0.0)


def test_a_dip_to_exactly_half_the_threshold_does_not_rearm():
    # The detector re-arms only once the departure falls *below* 0.5 * 4 N = 2 N.
    assert [o[0] for o in _step_departures(2.0)] == [2]


def test_a_dip_just_below_half_the_threshold_rearms():
    assert [o[0] for o in _step_departures(2.0 - 2.0 ** -10)] == [2, 4]


# Survivors of `make mutation` (docs/mutation.md), each killed by a known answer.

@pytest.mark.parametrize("entry", ENTRIES)
def test_a_force_held_from_the_first_row_is_no_spike(entry):
    # Row 0 has no earlier rows: its baseline is its own force, so a contact already
    # present when the recording starts departs by 0 N there and everywhere after.
    t = np.arange(40) / HZ
    wrench = np.tile([0.0, 0.0, 10.0], (40, 1))
    assert _onsets(entry, t, wrench) == []


def test_dataset_reflexes_passes_its_options_on():
    ds = LeRobotDataset(DEFAULT_SAMPLE)
    episode = next(e["episode_index"] for e in map(
        json.loads, (DEFAULT_SAMPLE / "meta/episodes.jsonl").read_text().splitlines())
        if e["obstacle"])
    assert dataset_reflexes(ds, episode) != []
    assert dataset_reflexes(ds, episode, threshold=1e6) == []


def test_bad_action_times_are_named():
    t, wrench, delta = _trajectory()
    with pytest.raises(InputError, match=r"^action_times must be strictly increasing"):
        reflex_latencies(t, wrench, delta, action_times=t[::-1])


@pytest.mark.parametrize("normal", [[0.0, 0.0, 0.0], [0.0, np.nan, 1.0], [1.0, 0.0],
                                    [0.0, 1.0, 0.0, 0.0]])
def test_a_given_normal_must_be_a_finite_non_zero_3_vector(normal):
    with pytest.raises(InputError, match=r"^normal must be a finite non-zero 3-vector"):
        reflex_latencies(*_trajectory(), normal=normal)


def test_a_given_normal_of_any_length_and_shape_is_its_direction():
    t, wrench, delta = _trajectory()
    (r,) = reflex_latencies(t, wrench, delta, normal=[[0.0], [0.5], [0.0]])
    np.testing.assert_allclose(r.normal, [0.0, 1.0, 0.0])
    assert r.response_index == 83


def test_reflex_latencies_passes_the_refractory_time_on():
    # the two contacts of test_two_contacts_give_two_results are 0.35 s apart
    t, wrench, delta = _trajectory()
    _, second, _ = _trajectory(spike_row=150)
    wrench[150:156] = second[150:156]
    assert len(reflex_latencies(t, wrench, delta)) == 2
    assert len(reflex_latencies(t, wrench, delta, refractory_s=0.5)) == 1


@pytest.mark.parametrize("times, message", [
    (np.zeros((4, 1)), "times must be a non-empty 1-d array, not shape [4, 1]"),
    (np.zeros(0), "times must be a non-empty 1-d array, not shape [0]"),
    (np.array([0.0, 0.1, np.inf, 0.3]), "times has non-finite values"),
    (np.array([0.0, 0.1, 0.1, 0.3, 0.2]), "times must be strictly increasing (row 2 is not)"),
    (np.array([0.0, 0.1, 0.1]), "times must be strictly increasing (row 2 is not)"),
    (np.array([0.0, 0.1, 0.2, 0.3, 0.2]), "times must be strictly increasing (row 4 is not)"),
])
def test_bad_times_are_named_with_the_first_bad_row(times, message):
    wrench = np.zeros((len(times), 3))
    with pytest.raises(InputError) as info:
        spike_onsets(times, wrench)
    assert str(info.value) == message


@pytest.mark.parametrize("options, refused", [
    (dict(threshold=0.0), True), (dict(baseline_s=0.0), True),
    (dict(baseline_s=0.0, refractory_s=1.0), True), (dict(refractory_s=-1e-9), True),
    (dict(threshold=0.5), False), (dict(refractory_s=0.0), False),
])
def test_detector_options_are_checked(options, refused):
    t, wrench = _one_row_spike(10.0)
    if refused:
        with pytest.raises(InputError, match=r"^threshold and baseline_s must be positive"):
            spike_onsets(t, wrench, **options)
    else:
        assert [o[0] for o in spike_onsets(t, wrench, **options)] == [100]


def test_the_peak_is_taken_over_the_refractory_window_and_a_spike_at_its_end_is_new():
    # 256 Hz (exact binary times), refractory 0.25 s = 64 rows: one-row spikes at rows 10
    # (6 N) and 74 (20 N), exactly one refractory time apart, quiet in between. Both are
    # onsets (>= refractory_s), and the first one's peak is its own 6 N: row 74 lies just
    # outside [t, t + refractory_s).
    t = np.arange(200) / 256
    wrench = np.zeros((200, 3))
    wrench[10, 0], wrench[74, 0] = 6.0, 20.0
    onsets = spike_onsets(t, wrench, refractory_s=0.25)
    assert [(row, peak) for row, _, peak in onsets] == [(10, 6.0), (74, 20.0)]
