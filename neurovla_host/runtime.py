"""The multi-rate control loop: cortex every few steps, cerebellum and spinal every step.

::

    runtime = PolicyRuntime(policy, accelerator, config.runtime)
    runtime.reset("Move the shoe to the top of the cooking pot.")
    for image, state in robot:                     # image only when the cortex runs
        step = runtime.step(state, image)          # StepRecord: actions, cycles, timing
        robot.apply(step.actions[0])

The cortex (:meth:`NeuroVLAPolicy.cortex`) runs on control steps ``0, N, 2N, ...`` (``N =
runtime.cortex_every``) and its tokens are held in between; the state history (the last
``policy.history`` states, the first one repeated at the start) feeds the cerebellum every
step. Every refinement pass sends its latents through a bounded queue
(:class:`AcceleratorQueue`, ``runtime.queue_depth``) to one accelerator (a
:class:`~quantize.backends.Backend`); a worker thread owns it, so an RTL simulator process
serves the whole run.

A reference accelerator (the golden model, normally) and the float spinal SNN can run beside
the device under test on the same latents: each step then records whether the accelerator
was bit-exact with the reference and how far its actions are from the float policy's.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field

import numpy as np
import torch

from quantize.backends import Backend, Result
from spinal_hw.config import RuntimeConfig
from spinal_hw.errors import InputError

from .policy import NeuroVLAPolicy

__all__ = ["AcceleratorQueue", "PolicyRuntime", "StepRecord"]

_STOP = object()


class AcceleratorQueue:
    """A worker thread that owns one accelerator and serves latent requests in order.

    :meth:`submit` blocks while ``depth`` requests wait (back-pressure on the host) and
    returns a :class:`~concurrent.futures.Future` of the :class:`~quantize.backends.Result`;
    an exception of the accelerator (a simulator that died) is raised by the future's
    ``result()``.
    """

    def __init__(self, accelerator: Backend, depth: int):
        self.accelerator = accelerator
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self.busy_s = 0.0
        self._thread = threading.Thread(target=self._serve, name="accelerator", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            latents, future = item
            if not future.set_running_or_notify_cancel():
                continue
            start = time.perf_counter()
            try:
                future.set_result(self.accelerator.infer(latents))
            except BaseException as err:  # handed to the caller through the future
                future.set_exception(err)
            finally:
                self.busy_s += time.perf_counter() - start

    def submit(self, latents: np.ndarray) -> Future:
        """Queue ``latents [n, T, d_in]``; the future resolves to a
        :class:`~quantize.backends.Result`."""
        future: Future = Future()
        self._queue.put((np.ascontiguousarray(latents, dtype=np.float32), future))
        return future

    def close(self) -> None:
        """Finish the queued requests, stop the worker (the accelerator stays open)."""
        self._queue.put(_STOP)
        self._thread.join()


@dataclass
class StepRecord:
    """One control step.

    Attributes
    ----------
    step : int
        Control step index since :meth:`PolicyRuntime.reset`.
    cortex_ran : bool
        Whether the cortex ran at this step.
    actions : ndarray
        ``[T, d_out]``: the last refinement pass's action chunk from the accelerator.
    passes : list of Result
        The accelerator's result of each refinement pass.
    float_actions : ndarray or None
        The float policy's chunk on the same observation (when asked for).
    bit_exact : bool or None
        Every pass equal to the reference accelerator (actions and spike counts).
    cycles : int or None
        Accelerator cycles of the step (all passes, run one after another).
    timing : dict of str to float
        Wall seconds: ``cortex``, ``cerebellum``, ``accelerator`` (waiting on the queue),
        ``reference``, ``float_policy``, ``total``.
    latents : list of ndarray
        Each pass's latents ``[1, T, d_in]`` as sent to the accelerator.
    """

    step: int
    cortex_ran: bool
    actions: np.ndarray
    passes: list[Result]
    float_actions: np.ndarray | None = None
    bit_exact: bool | None = None
    cycles: int | None = None
    timing: dict[str, float] = field(default_factory=dict)
    latents: list[np.ndarray] = field(default_factory=list)


class PolicyRuntime:
    """The control loop around one policy and one accelerator; see the module docstring.

    Parameters
    ----------
    policy : NeuroVLAPolicy
    accelerator : Backend
        The device under test; served through an :class:`AcceleratorQueue`.
    config : RuntimeConfig
    reference : Backend, optional
        Run on the same latents every pass, for ``StepRecord.bit_exact``.
    float_reference : bool
        Also run the float policy (float spinal SNN, its own refinement) every step.
    write_back : callable, optional
        ``(history, actions) -> history`` between refinement passes (default: the
        cerebellum's :class:`~neurovla_host.cerebellum.StateWriteBack`).
    """

    def __init__(self, policy: NeuroVLAPolicy, accelerator: Backend,
                 config: RuntimeConfig, *, reference: Backend | None = None,
                 float_reference: bool = False,
                 write_back: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None):
        self.policy, self.config = policy, config
        torch.set_num_threads(config.torch_threads)
        self.queue = AcceleratorQueue(accelerator, config.queue_depth)
        self.reference, self.float_reference = reference, float_reference
        self.write_back = write_back
        self.history_len = policy.config.policy.history
        self.state_dim = policy.config.policy.state_dim
        self.reset("")

    def reset(self, instruction: str) -> None:
        """Start an episode: forget the tokens and the state history."""
        self.instruction = instruction
        self._tokens: torch.Tensor | None = None
        self._history: list[np.ndarray] = []
        self._step = 0

    def _push_state(self, state: np.ndarray) -> torch.Tensor:
        state = np.asarray(state, dtype=np.float32).reshape(-1)
        if state.shape != (self.state_dim,):
            raise InputError(f"state must have {self.state_dim} elements (policy.state_dim), "
                             f"not {state.size}")
        if not self._history:
            self._history = [state] * self.history_len
        self._history = [*self._history[1:], state]
        return torch.from_numpy(np.stack(self._history))[None]

    @torch.no_grad()
    def step(self, state: np.ndarray, image: np.ndarray | None = None) -> StepRecord:
        """One control step from the robot ``state`` and, on cortex steps, ``image``
        (``[3, H, W]`` float in [0, 1] or ``[H, W, 3]`` uint8)."""
        t0 = time.perf_counter()
        timing = dict.fromkeys(("cortex", "cerebellum", "accelerator", "reference",
                                "float_policy"), 0.0)
        history = self._push_state(state)
        cortex_ran = self._step % self.config.cortex_every == 0 or self._tokens is None
        if cortex_ran:
            if image is None:
                raise InputError(f"control step {self._step} runs the cortex and needs an "
                                 f"image")
            start = time.perf_counter()
            self._tokens = self.policy.cortex(_image_tensor(image), [self.instruction])
            timing["cortex"] = time.perf_counter() - start
        passes: list[Result] = []
        sent: list[np.ndarray] = []
        exact = [True]

        def spinal(tokens: torch.Tensor) -> torch.Tensor:
            latents = tokens.numpy()
            start = time.perf_counter()
            result = self.queue.submit(latents).result()
            timing["accelerator"] += time.perf_counter() - start
            passes.append(result)
            sent.append(latents)
            if self.reference is not None:
                start = time.perf_counter()
                ref = self.reference.infer(latents)
                exact[0] &= bool(np.array_equal(ref.actions_int, result.actions_int)
                                 and np.array_equal(ref.spike_counts, result.spike_counts))
                timing["reference"] += time.perf_counter() - start
            return torch.from_numpy(np.asarray(result.actions, dtype=np.float32))

        start = time.perf_counter()
        refined = self.policy.act(self._tokens, history, spinal, self.write_back)
        timing["cerebellum"] = (time.perf_counter() - start - timing["accelerator"]
                                - timing["reference"])
        float_actions = None
        if self.float_reference:
            start = time.perf_counter()
            float_actions = self.policy.act(self._tokens, history, None,
                                            self.write_back).actions[-1][0].numpy()
            timing["float_policy"] = time.perf_counter() - start
        cycles = None
        if all("cycles" in p.counters for p in passes):
            cycles = int(sum(int(p.counters["cycles"].sum()) for p in passes))
        timing["total"] = time.perf_counter() - t0
        record = StepRecord(self._step, cortex_ran, refined.actions[-1][0].numpy(), passes,
                            float_actions, exact[0] if self.reference is not None else None,
                            cycles, timing, sent)
        self._step += 1
        return record

    def close(self) -> None:
        """Stop the queue's worker (the accelerators are closed by their owner)."""
        self.queue.close()


def _image_tensor(image: np.ndarray) -> torch.Tensor:
    x = np.asarray(image)
    if x.ndim == 3 and x.shape[-1] == 3 and x.dtype == np.uint8:
        x = x.transpose(2, 0, 1).astype(np.float32) / 255.0
    # A uint8 image left channels-first would reach the cortex as 0..255, not 0..1.
    if x.ndim != 3 or x.shape[0] != 3 or x.dtype == np.uint8:
        raise InputError(f"image must be [3, H, W] float or [H, W, 3] uint8, not "
                         f"{list(x.shape)} {x.dtype}")
    return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))[None]
