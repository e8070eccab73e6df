"""Episode replay: the training history is the runtime's at every step, the cortex frames
are the decoded frames at the recorded frame index, each step's observation is the recorded
state with the frame on cortex steps, and the write-back integrates in the dataset's units."""

from __future__ import annotations

import json
from types import SimpleNamespace

import av
import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
import torch.nn.functional as F

from neurovla_host import replay
from neurovla_host.mapping import PolicyDataset
from neurovla_host.recorder import DEFAULT_SAMPLE
from neurovla_host.runtime import PolicyRuntime
from spinal_hw.config import load_config
from spinal_hw.errors import InputError

from .conftest import CONFIGS
from .test_lerobot import DATA


def _stand_in(size: int) -> SimpleNamespace:
    """A policy as RecordedEpisode reads it: only its image size."""
    return SimpleNamespace(config=SimpleNamespace(policy=SimpleNamespace(image_size=size)))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "3"])
def test_a_step_limit_other_than_an_integer_from_one_is_refused(bad):
    with pytest.raises(InputError, match=r"max_steps \(--max-steps\) must be an integer >= 1"):
        replay.check_max_steps(bad)
    config = load_config(CONFIGS / "compact.yaml")
    with pytest.raises(InputError, match=r"max_steps \(--max-steps\)"):
        replay.load_episodes(PolicyDataset(DATA), [0], _stand_in(8), config, bad)


@pytest.mark.parametrize("good", [1, 7, np.int64(3), None])
def test_a_step_limit_from_one_or_none_is_taken(good):
    replay.check_max_steps(good)


def test_each_step_observes_the_recorded_state_and_the_frame_on_cortex_steps():
    dataset = PolicyDataset(DATA)
    ep = replay.RecordedEpisode(dataset, 1, _stand_in(16), cortex_every=4, max_steps=10)
    seen = list(ep.observations())
    assert [s for s, _, _ in seen] == list(range(10)) == list(range(ep.steps))
    assert ep.cortex_steps == [0, 4, 8]
    for s, state, image in seen:
        np.testing.assert_array_equal(state, ep.data.states[s])
        if s % 4:
            assert image is None
        else:
            assert image.shape == (3, 16, 16) and image.dtype == np.float32
            np.testing.assert_array_equal(image, ep.images[s])
    whole = replay.RecordedEpisode(dataset, 1, _stand_in(16), cortex_every=4, max_steps=None)
    assert whole.steps == len(whole.data.states) == dataset.dataset.episode_info(1).length


def test_the_write_back_integrates_the_actions_in_the_datasets_units():
    dataset = PolicyDataset(DEFAULT_SAMPLE)
    ep = dataset.episode(0)
    h, k = 4, 3
    history = torch.from_numpy(ep.states[:h].copy())[None]
    # a raw step three quarters up each element's q01..q99 range (no clip), gripper closed
    stats = json.loads((DEFAULT_SAMPLE / "meta" / "stats.json").read_text())
    low, high = (np.array(stats["action.delta_eef_position"][q]
                          + stats["action.delta_eef_rotation"][q]) for q in ("q01", "q99"))
    raw = np.append(low + 0.75 * (high - low), 1.0)
    actions = torch.from_numpy(np.tile(dataset.normalize_actions(raw), (1, k, 1)).astype(
        np.float32))
    out = replay.DatasetWriteBack(dataset)(history, actions)
    assert out.shape == history.shape
    newest = ep.states[h - 1].astype(np.float64)
    for j in range(k):
        expected = newest.copy()
        expected[:6] += raw[:6] * (j + 1)  # position and axis-angle, not the gripper
        np.testing.assert_allclose(out[0, h - k + j].numpy(), expected, atol=1e-6)
        assert np.abs(out[0, h - k + j].numpy()[:3] - newest[:3]).max() > 1e-4
    np.testing.assert_array_equal(out[0, :h - k], history[0, k:])


class _NoDevice:
    """An accelerator that is never asked for anything (the stand-in policy acts alone), so
    it needs none of an accelerator's methods."""

    name = "none"


class _Recorder:
    """A stand-in policy for :class:`PolicyRuntime` that records the state history each
    step hands to the cerebellum (and acts with zeros); nothing runs on the accelerator."""

    def __init__(self, config):
        self.config = config
        self.histories = []

    def cortex(self, images, instructions):
        return torch.zeros(1, self.config.network.timesteps, self.config.network.d_in)

    def act(self, tokens, history, spinal, write_back):
        self.histories.append(history.clone())
        zeros = torch.zeros(1, self.config.network.timesteps, self.config.network.d_out)
        return SimpleNamespace(actions=[zeros], tokens=[])


def test_the_training_history_is_the_runtimes_history_at_every_recorded_step():
    config = load_config(CONFIGS / "compact.yaml")
    h = config.policy.history
    states = PolicyDataset(DEFAULT_SAMPLE).episode(1).states
    steps = np.arange(h + 8)  # before, at and past a full history
    policy = _Recorder(config)
    runtime = PolicyRuntime(policy, _NoDevice(), config.runtime)
    runtime.reset("pick")
    try:
        for s in steps:
            runtime.step(states[s], np.zeros((8, 8, 3), dtype=np.uint8))
    finally:
        runtime.close()
    training = replay.recorded_histories(states, steps, h)
    assert training.shape == (len(steps), h, states.shape[1])
    for s in steps:
        np.testing.assert_array_equal(policy.histories[s][0].numpy(), training[s], err_msg=s)
    # Known answers: the newest state is the step's own, the first state fills the start.
    np.testing.assert_array_equal(training[:, -1], states[steps])
    np.testing.assert_array_equal(training[3], states[[0] * (h - 3) + [1, 2, 3]])
    np.testing.assert_array_equal(training[h + 7], states[8:h + 8])


def test_the_cortex_frames_are_the_decoded_frames_at_the_recorded_frame_index():
    dataset = PolicyDataset(DATA)
    size = 32
    stand_in = SimpleNamespace(config=SimpleNamespace(policy=SimpleNamespace(image_size=size)))
    ep = replay.RecordedEpisode(dataset, 2, stand_in, cortex_every=7, max_steps=22)
    assert ep.cortex_steps == [0, 7, 14, 21]
    column = pq.read_table(DATA / "data/chunk-000/episode_000002.parquet",
                           columns=["frame_index"]).column("frame_index").to_pylist()
    wanted = {int(column[s]) for s in ep.cortex_steps}
    decoded = {}
    with av.open(str(DATA / "videos/chunk-000/video.ego_view/episode_000002.mp4")) as video:
        for i, frame in enumerate(video.decode(video=0)):
            if i in wanted:
                decoded[i] = frame.to_ndarray(format="rgb24")
            if i >= max(wanted):
                break
    for s in ep.cortex_steps:
        x = torch.from_numpy(decoded[int(column[s])]).permute(2, 0, 1)[None].float() / 255.0
        expected = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False)
        np.testing.assert_array_equal(ep.images[s], expected[0].numpy(), err_msg=s)
