"""Episode replay: a recorded episode fed to the policy exactly as the runtime feeds it.

Co-simulation (:mod:`neurovla_host.cosim`), training (:mod:`neurovla_host.train`) and the
smoothness measure (:mod:`neurovla_host.smoothness`) all replay recorded episodes open loop,
by the rules of :mod:`neurovla_host.runtime`:

* the cortex sees the camera frame of control steps ``0, N, 2N, ...`` (``N =
  runtime.cortex_every``), decoded at the recorded ``frame_index``, and its tokens are held
  in between;
* the cerebellum sees the last ``policy.history`` recorded states, oldest first, the first
  state repeated before the episode starts (:func:`recorded_histories`);
* between refinement passes the actions are un-normalised into the dataset's units and
  integrated into the state history (:class:`DatasetWriteBack`).

Two forms. :class:`RecordedEpisode` holds an episode's states and resized cortex frames and
yields each step's observation, step by step as the runtime receives them
(:meth:`RecordedEpisode.observations`), or gives any steps' cortex tokens at once
(:meth:`RecordedEpisode.cortex_tokens`, with :func:`recorded_histories`: co-simulation's
chunks). Batched, for training and evaluation:
:func:`prepare_data` runs the frozen cortex backbone once per cortex frame and caches its
hidden states in a :class:`PolicyData`, whose samples any batch of steps is drawn from, and
:func:`predict` replays the policy on chosen steps of an episode.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from spinal_hw.config import Config
from spinal_hw.errors import InputError

from .cerebellum import StateWriteBack
from .mapping import PolicyDataset, PolicyEpisode
from .policy import NeuroVLAPolicy

__all__ = ["CHUNK", "DatasetWriteBack", "EpisodeData", "PolicyData", "RecordedEpisode",
           "check_max_steps", "load_episodes", "predict", "prepare_data",
           "recorded_histories"]

#: Rows the frozen cortex and the evaluation run at once (bounded memory, same results).
CHUNK = 256


def check_max_steps(max_steps: int | None) -> None:
    """Refuse a step limit that is not an integer >= 1 (``None``: whole episodes).

    Raises
    ------
    InputError
        One line naming the option.
    """
    if isinstance(max_steps, bool) or (max_steps is not None and (
            not isinstance(max_steps, (int, np.integer)) or max_steps < 1)):
        raise InputError(f"max_steps (--max-steps) must be an integer >= 1, or None for "
                         f"whole episodes, not {max_steps!r}")


class DatasetWriteBack:
    """Write-back between refinement passes in the dataset's units: the normalised actions
    are un-normalised (``meta/stats.json``) before they are integrated into the state."""

    def __init__(self, dataset: PolicyDataset):
        self.dataset = dataset
        self.inner = StateWriteBack()

    def __call__(self, history: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        raw = self.dataset.unnormalize_actions(actions.detach().numpy())
        return self.inner(history, torch.from_numpy(raw).to(history.dtype))


class RecordedEpisode:
    """One recorded episode cut to ``max_steps``, with the frames the cortex will read.

    Attributes
    ----------
    data : PolicyEpisode
        The whole episode through the dataset's mapping.
    steps : int
        Control steps replayed (at most ``max_steps``).
    cortex_every : int
        ``N``: the cortex runs every ``N`` control steps.
    cortex_steps : list of int
        The steps the cortex runs on: ``0, N, 2N, ...``.
    images : dict of int to ndarray
        Cortex step -> its camera frame ``[3, S, S]`` float32 in [0, 1], decoded at the
        recorded ``frame_index`` and resized to the policy's ``image_size``.
    """

    def __init__(self, dataset: PolicyDataset, index: int, policy: NeuroVLAPolicy,
                 cortex_every: int, max_steps: int | None):
        check_max_steps(max_steps)
        self.data: PolicyEpisode = dataset.episode(index)
        n = len(self.data.states) if max_steps is None else min(max_steps,
                                                                len(self.data.states))
        self.steps = n
        self.cortex_every = cortex_every
        self.cortex_steps = list(range(0, n, cortex_every))
        camera = dataset.mapping.camera
        frames = dataset.dataset.frames(index, camera,
                                        [int(self.data.frame_index[s]) for s in self.cortex_steps])
        size = policy.config.policy.image_size
        # Resized once here exactly as the encoder would, so each frame is decoded only once.
        x = torch.from_numpy(frames).permute(0, 3, 1, 2).to(torch.float32) / 255.0
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False)
        self.images = dict(zip(self.cortex_steps, x.numpy(), strict=True))

    def cortex_tokens(self, policy: NeuroVLAPolicy, steps: np.ndarray) -> Tensor:
        """``[n, K, d_in]``: the tokens each of ``steps`` reads, those of the last cortex step
        (the runtime holds them in between); the cortex runs once per frame, batched."""
        held = steps - steps % self.cortex_every
        frames = np.unique(held)
        images = torch.from_numpy(np.stack([self.images[int(f)] for f in frames]))
        tokens = policy.cortex(images, [self.data.task] * len(frames))
        return tokens[torch.from_numpy(np.searchsorted(frames, held))]

    def observations(self) -> Iterator[tuple[int, np.ndarray, np.ndarray | None]]:
        """``(step, state, image)`` of each step in order, as the runtime receives them: the
        recorded state, and the camera frame on cortex steps (``None`` between them)."""
        for s in range(self.steps):
            yield s, self.data.states[s], self.images.get(s)


def load_episodes(dataset: PolicyDataset, episodes: Sequence[int], policy: NeuroVLAPolicy,
                  config: Config, max_steps: int | None) -> list[RecordedEpisode]:
    """The :class:`RecordedEpisode` of each of ``episodes``, the cortex every
    ``config.runtime.cortex_every`` steps."""
    return [RecordedEpisode(dataset, e, policy, config.runtime.cortex_every, max_steps)
            for e in episodes]


def recorded_histories(states, steps: np.ndarray, length: int):
    """``[n, length, d_state]`` histories of recorded ``states`` ending at ``steps``, oldest
    first, the first state repeated before the episode starts (the runtime's rule)."""
    return states[np.clip(steps[:, None] + np.arange(-length + 1, 1), 0, None)]


@dataclass
class EpisodeData:
    """One recorded episode prepared for the policy.

    Attributes
    ----------
    index : int
        Episode index.
    states : Tensor
        ``[T, d_state]`` raw recorded states.
    actions : Tensor
        ``[T, d_out]`` normalised recorded actions.
    raw_actions : ndarray
        ``[T, d_out]`` before normalisation.
    frame : ndarray
        ``[T]`` int64: row of :attr:`PolicyData.memory` holding the cortex frame of each step.
    """

    index: int
    states: Tensor
    actions: Tensor
    raw_actions: np.ndarray
    frame: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.states)


class PolicyData:
    """Recorded episodes with the frozen cortex's hidden states cached per cortex frame.

    Attributes
    ----------
    dataset : PolicyDataset
    episodes : list of EpisodeData
    memory : list of Tensor
        The Q-Former's inputs, one ``[F, L, cortex_hidden]`` tensor per layer it reads, one
        row per cortex frame of all episodes (padded to the longest instruction).
    mask : Tensor
        ``[F, L]`` bool, false on padding.
    history, timesteps : int
        State-history length and chunk length ``K``.
    """

    def __init__(self, dataset: PolicyDataset, episodes: list[EpisodeData],
                 memory: list[Tensor], mask: Tensor, history: int, timesteps: int):
        self.dataset, self.episodes = dataset, episodes
        self.memory, self.mask = memory, mask
        self.history, self.timesteps = history, timesteps
        self.samples = np.array([(e, s) for e, ep in enumerate(episodes)
                                 for s in range(ep.steps - timesteps + 1)], dtype=np.int64)

    def histories(self, episode: EpisodeData, steps: np.ndarray) -> Tensor:
        """``[n, H, d_state]`` state histories at ``steps`` (oldest first, as the runtime)."""
        return recorded_histories(episode.states, steps, self.history)

    def chunks(self, episode: EpisodeData, steps: np.ndarray) -> Tensor:
        """``[n, K, d_out]`` recorded action chunks starting at ``steps``."""
        return episode.actions[steps[:, None] + np.arange(self.timesteps)]

    def observations(self, episode: EpisodeData, steps: np.ndarray
                     ) -> tuple[list[Tensor], Tensor, Tensor]:
        """``(Q-Former inputs, mask, state histories)`` of ``steps`` of one episode."""
        frames = episode.frame[steps]
        return [m[frames] for m in self.memory], self.mask[frames], \
            self.histories(episode, steps)

    def batch(self, rows: np.ndarray) -> tuple[list[Tensor], Tensor, Tensor, Tensor]:
        """Samples ``rows`` of :attr:`samples`: ``(Q-Former inputs, mask, histories, chunks)``."""
        memory, masks, hists, chunks = [], [], [], []
        for e in np.unique(self.samples[rows, 0]):
            steps = self.samples[rows[self.samples[rows, 0] == e], 1]
            ep = self.episodes[e]
            mem, mask, hist = self.observations(ep, steps)
            memory.append(mem)
            masks.append(mask)
            hists.append(hist)
            chunks.append(self.chunks(ep, steps))
        return ([torch.cat(layer) for layer in zip(*memory, strict=True)], torch.cat(masks),
                torch.cat(hists), torch.cat(chunks))


@torch.no_grad()
def prepare_data(policy: NeuroVLAPolicy, dataset: PolicyDataset, episodes: Sequence[int],
                 config: Config) -> PolicyData:
    """Decode the cortex frames of ``episodes`` and run the frozen backbone on them once."""
    recorded = load_episodes(dataset, episodes, policy, config, None)
    layers = policy.layer_qformer.layer_indices
    memory: list[list[Tensor]] = [[] for _ in layers]
    masks: list[Tensor] = []
    prepared = []
    every = config.runtime.cortex_every
    offset = 0
    for rec in recorded:
        steps = rec.cortex_steps
        images = torch.from_numpy(np.stack([rec.images[s] for s in steps]))
        for lo in range(0, len(steps), CHUNK):
            part = images[lo:lo + CHUNK]
            out = policy.vlm(part, [rec.data.task] * len(part))
            for store, i in zip(memory, layers, strict=True):
                store.append(out.hidden_states[i])
            masks.append(out.mask)
        frame = offset + np.arange(rec.steps) // every
        offset += len(steps)
        prepared.append(EpisodeData(rec.data.index, torch.from_numpy(rec.data.states),
                                    torch.from_numpy(rec.data.actions), rec.data.raw_actions,
                                    frame))
    width = max(m.shape[1] for m in masks)

    def pad(x: Tensor) -> Tensor:
        return torch.nn.functional.pad(x, (0, 0, 0, width - x.shape[1])) if x.ndim == 3 else \
            torch.nn.functional.pad(x, (0, width - x.shape[1]), value=False)

    return PolicyData(dataset, prepared, [torch.cat([pad(x) for x in store]) for store in memory],
                      torch.cat([pad(m) for m in masks]), config.policy.history,
                      config.network.timesteps)


def predict(policy: NeuroVLAPolicy, data: PolicyData, episode: EpisodeData,
            steps: np.ndarray, *, cerebellum: bool = True,
            spinal: Callable[[Tensor], Tensor] | None = None) -> list[Tensor]:
    """Action chunks ``[n, K, d_out]`` of every pass at ``steps`` (open loop on the recording).

    ``cerebellum=False`` sends the Q-Former's tokens straight to the spinal SNN: no FiLM,
    one pass.
    """
    out: list[list[Tensor]] = []
    write_back = DatasetWriteBack(data.dataset)
    with torch.no_grad():
        for lo in range(0, len(steps), CHUNK):
            mem, mask, hist = data.observations(episode, steps[lo:lo + CHUNK])
            tokens = policy.layer_qformer(mem, mask)
            if cerebellum:
                passes = policy.act(tokens, hist, spinal, write_back).actions
            else:
                passes = [(spinal or policy.spinal)(tokens)]
            out.append(passes)
    return [torch.cat(p) for p in zip(*out, strict=True)]
