"""The multi-rate runtime: the cortex runs every N steps, every refinement pass goes through
the bounded accelerator queue, the golden reference catches a backend that is not
bit-exact, and the step API works without any recording."""

from __future__ import annotations

import copy
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from neurovla_host.accelerators import make_accelerator
from neurovla_host.policy import build_policy
from neurovla_host.runtime import AcceleratorQueue, PolicyRuntime
from quantize.backends import Backend, Result
from quantize.flow import quantize_to_directory
from quantize.latents import synthetic_latents
from spinal_hw.config import RuntimeConfig, load_config
from spinal_hw.errors import InputError, SimulatorError

from .conftest import CONFIGS
from .naive_reference import naive_infer


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    config = load_config(CONFIGS / "compact.yaml")
    policy = build_policy(config)
    net = config.network
    x = synthetic_latents(64, net.timesteps, net.d_in, 1)
    # Saved, so that the float backend finds the float model beside the integer arrays.
    artifact, _ = quantize_to_directory(policy.spinal, config, x, x, "synthetic",
                                        tmp_path_factory.mktemp("rt") / "art", {})
    return config, policy, artifact


def _image(seed):
    return np.random.default_rng(seed).integers(0, 256, (48, 64, 3), dtype=np.uint8)


class _RecordedCycles(Backend):
    """The golden backend, except that call ``k`` (from 0) reports ``1000 + k`` cycles: the
    runtime's per-step total can then be checked against numbers known beforehand."""

    name = "recorded"

    def __init__(self, artifact):
        self.inner, self.calls = make_accelerator("golden", artifact), 0

    def infer(self, latents):
        out = self.inner.infer(latents)
        out.counters["cycles"] = np.array([1000 + self.calls])
        self.calls += 1
        return out

    def close(self):
        self.inner.close()


def test_cortex_runs_every_n_steps_and_tokens_are_held(setup):
    config, policy, artifact = setup
    calls = []
    cortex = policy.cortex

    def counted(images, instructions):
        calls.append(images.shape)
        return cortex(images, instructions)

    policy.cortex = counted
    try:
        with _RecordedCycles(artifact) as accel:
            rt = PolicyRuntime(policy, accel, RuntimeConfig(cortex_every=3, queue_depth=2))
            rt.reset("pick up the cup")
            state = np.zeros(config.policy.state_dim, dtype=np.float32)
            records = [rt.step(state, _image(s) if s % 3 == 0 else None) for s in range(7)]
            rt.close()
    finally:
        del policy.cortex
    assert [r.cortex_ran for r in records] == [s % 3 == 0 for s in range(7)]
    assert len(calls) == 3
    # One inference per refinement pass; a step's cycles are its passes' run one after the
    # other: step s of two passes gets calls 2s and 2s + 1, (1000 + 2s) + (1001 + 2s).
    assert config.policy.passes == 2
    assert all(len(r.passes) == 2 for r in records)
    assert [r.cycles for r in records] == [2001, 2005, 2009, 2013, 2017, 2021, 2025]


def test_golden_reference_passes_golden_and_catches_float(setup):
    config, policy, artifact = setup
    state = np.linspace(-1, 1, config.policy.state_dim)
    results = {}
    for name in ("golden", "float"):
        with make_accelerator(name, artifact) as accel, \
                make_accelerator("golden", artifact) as ref:
            rt = PolicyRuntime(policy, accel, RuntimeConfig(cortex_every=2), reference=ref,
                               float_reference=True)
            rt.reset("place")
            results[name] = [rt.step(state + 0.1 * s, _image(s)) for s in range(3)]
            rt.close()
    assert all(r.bit_exact for r in results["golden"])
    assert not any(r.bit_exact for r in results["float"])
    # Each step's actions are the last pass's, from the backend on the latents it was sent:
    # the naive reference of docs/numerics.md (golden), the in-memory float model (float).
    model = copy.deepcopy(policy.spinal).double().eval()
    for golden_step, float_step in zip(results["golden"], results["float"], strict=True):
        actions_int, _ = naive_infer(artifact, golden_step.latents[-1])
        np.testing.assert_array_equal(golden_step.actions, (
            actions_int * artifact.integrator.scale).astype(np.float32)[0])
        with torch.no_grad():
            direct = model(torch.from_numpy(float_step.latents[-1].astype(np.float64)))
        np.testing.assert_allclose(float_step.actions, direct[0].numpy(), rtol=0, atol=1e-6)
    # The float reference is the float policy called directly on the same observation: the
    # cortex on the step's image (held at step 1), the history with the first state repeated.
    h = config.policy.history
    for s in range(3):
        image = torch.from_numpy(_image(s - s % 2).transpose(2, 0, 1).astype(np.float32) / 255)
        with torch.no_grad():
            tokens = policy.cortex(image[None], ["place"])
            states = [state + 0.1 * k for k in [0] * (h - s - 1) + list(range(s + 1))]
            history = torch.from_numpy(np.stack(states).astype(np.float32))[None]
            expected = policy.act(tokens, history).actions[-1][0].numpy()
        for name in ("golden", "float"):
            np.testing.assert_allclose(results[name][s].float_actions, expected, rtol=0,
                                       atol=1e-6)


def test_state_history_starts_from_the_first_state_repeated(setup):
    config, policy, artifact = setup
    seen = []
    act = policy.act

    def spy(tokens, history, *args):
        seen.append(history.clone())
        return act(tokens, history, *args)

    policy.act = spy
    try:
        with make_accelerator("golden", artifact) as accel:
            rt = PolicyRuntime(policy, accel, RuntimeConfig())
            rt.reset("x")
            first = np.full(config.policy.state_dim, 2.0)
            rt.step(first, _image(0))
            rt.step(first + 1, None)
            rt.close()
    finally:
        del policy.act
    h = config.policy.history
    assert torch.equal(seen[0], torch.full((1, h, config.policy.state_dim), 2.0))
    assert torch.equal(seen[1][0, -1], torch.full((config.policy.state_dim,), 3.0))
    assert torch.equal(seen[1][0, :-1], seen[0][0, 1:])


def test_bad_steps_are_named(setup):
    config, policy, artifact = setup
    with make_accelerator("golden", artifact) as accel:
        rt = PolicyRuntime(policy, accel, RuntimeConfig())
        rt.reset("x")
        with pytest.raises(InputError, match="state must have 14 elements"):
            rt.step(np.zeros(3), _image(0))
        with pytest.raises(InputError, match="control step 0 runs the cortex and needs an "
                                             "image"):
            rt.step(np.zeros(config.policy.state_dim), None)
        rt.close()


class _Slow(Backend):
    """Records the order it serves requests in; fails on request ``fail_at``."""

    name = "slow"

    def __init__(self, fail_at=None):
        self.order, self.fail_at, self.gate = [], fail_at, threading.Event()

    def infer(self, latents):
        self.gate.wait(5)
        self.order.append(float(latents[0, 0, 0]))
        if len(self.order) == self.fail_at:
            raise SimulatorError("the simulator died")
        return Result(latents, latents.astype(np.int64), np.zeros((1, 1, 1)))


def test_queue_is_bounded_in_order_and_passes_errors_on():
    accel = _Slow(fail_at=3)
    q = AcceleratorQueue(accel, depth=2)
    futures = [q.submit(np.full((1, 1, 1), k)) for k in range(2)]
    # The worker holds request 0; 1 and 2 fill the queue; a fourth submit must block.
    futures.append(q.submit(np.full((1, 1, 1), 2)))
    blocked = threading.Thread(target=lambda: futures.append(q.submit(np.full((1, 1, 1), 3))))
    blocked.start()
    time.sleep(0.3)
    assert blocked.is_alive()
    accel.gate.set()
    blocked.join(5)
    assert float(futures[0].result().actions[0, 0, 0]) == 0
    assert float(futures[1].result().actions[0, 0, 0]) == 1
    with pytest.raises(SimulatorError, match="died"):
        futures[2].result()
    assert float(futures[3].result().actions[0, 0, 0]) == 3
    q.close()
    assert accel.order == [0, 1, 2, 3]


def _one_step(policy, artifact, state, image, *, reset="x", write_back=None):
    with make_accelerator("golden", artifact) as accel:
        rt = PolicyRuntime(policy, accel, RuntimeConfig(), write_back=write_back)
        if reset is not None:
            rt.reset(reset)
        try:
            return rt.step(state, image)
        finally:
            rt.close()


@pytest.mark.parametrize(("image", "shown"), [
    (np.zeros((48, 64), np.uint8), "[48, 64] uint8"),
    (np.zeros((3, 48), np.float32), "[3, 48] float32"),
    (np.zeros((1, 3, 48, 64), np.float32), "[1, 3, 48, 64] float32"),
    (np.zeros((3, 48, 64), np.uint8), "[3, 48, 64] uint8"),
    (np.zeros((48, 64, 4), np.uint8), "[48, 64, 4] uint8"),
])
def test_images_other_than_chw_float_or_hwc_uint8_are_refused_by_shape(setup, image, shown):
    config, policy, artifact = setup
    with pytest.raises(InputError) as err:
        _one_step(policy, artifact, np.zeros(config.policy.state_dim), image)
    assert str(err.value) == f"image must be [3, H, W] float or [H, W, 3] uint8, not {shown}"


def test_uint8_and_float64_images_give_the_float32_image_actions(setup):
    config, policy, artifact = setup
    state = np.linspace(-1, 1, config.policy.state_dim).astype(np.float32)
    hwc = _image(5)
    chw = hwc.transpose(2, 0, 1).astype(np.float32) / np.float32(255)
    expected = _one_step(policy, artifact, state, chw).actions
    for image in (hwc, chw.astype(np.float64)):
        np.testing.assert_array_equal(_one_step(policy, artifact, state, image).actions,
                                      expected)


def test_float64_list_and_row_states_give_the_flat_float32_state_actions(setup):
    config, policy, artifact = setup
    state = np.linspace(-1, 1, config.policy.state_dim).astype(np.float32)
    expected = _one_step(policy, artifact, state, _image(1)).actions
    for given in (state.astype(np.float64), state.tolist(), state[None, :]):
        np.testing.assert_array_equal(_one_step(policy, artifact, given, _image(1)).actions,
                                      expected)


def test_the_given_write_back_runs_between_the_refinement_passes(setup):
    config, policy, artifact = setup
    calls = []

    def frozen(history, actions):
        calls.append(actions.shape)
        return history

    state = np.linspace(-1, 1, config.policy.state_dim).astype(np.float32)
    step = _one_step(policy, artifact, state, _image(2), write_back=frozen)
    assert len(calls) == config.policy.passes - 1
    # A write-back that keeps the history makes every pass see the same input as the first.
    np.testing.assert_array_equal(step.latents[0], step.latents[-1])


def test_a_runtime_never_reset_runs_with_the_empty_instruction(setup):
    config, policy, artifact = setup
    state = np.zeros(config.policy.state_dim, np.float32)
    fresh = _one_step(policy, artifact, state, _image(3), reset=None)
    np.testing.assert_array_equal(
        fresh.actions, _one_step(policy, artifact, state, _image(3), reset="").actions)
    assert not np.array_equal(
        fresh.actions, _one_step(policy, artifact, state, _image(3), reset="XXXX").actions)


class _Sleepy(Backend):
    """Serves every request after 20 ms, with no artifact behind it."""

    name = "sleepy"

    def __init__(self):
        pass

    def infer(self, latents):
        time.sleep(0.02)
        return Result(latents, latents.astype(np.int64), np.zeros((1, 1, 1)))


def test_queue_busy_time_is_the_accelerators_serving_time_only():
    q = AcceleratorQueue(_Sleepy(), depth=2)
    assert q.busy_s == 0.0
    start = time.perf_counter()
    for k in range(3):
        q.submit(np.full((1, 1, 1), k)).result()
    elapsed = time.perf_counter() - start
    q.close()
    assert 3 * 0.02 <= q.busy_s <= elapsed


def test_an_unclosed_queue_does_not_keep_the_interpreter_alive():
    # The worker blocks on an empty queue for ever: only a daemon thread lets Python exit.
    code = ("import numpy as np\n"
            "from tests.test_runtime import _Sleepy\n"
            "from neurovla_host.runtime import AcceleratorQueue\n"
            "q = AcceleratorQueue(_Sleepy(), depth=1)\n"
            "q.submit(np.zeros((1, 1, 1))).result()\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1],
                          timeout=120, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


class _Dtypes(_Sleepy):
    """Records the dtype and layout of the latents it is served."""

    def __init__(self):
        self.seen = []

    def infer(self, latents):
        self.seen.append((latents.dtype, latents.flags.c_contiguous))
        return super().infer(latents)


def test_the_queue_serves_float32_contiguous_latents_whatever_it_is_given():
    accel = _Dtypes()
    q = AcceleratorQueue(accel, depth=1)
    q.submit(np.zeros((1, 4, 6), np.float64)[:, ::2]).result()
    q.close()
    assert accel.seen == [(np.float32, True)]
