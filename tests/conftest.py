"""Shared fixtures: small networks of the upstream topology, quantised on the fly."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, settings

from quantize.latents import synthetic_latents
from quantize.quantizer import quantize_model
from quantize.spinal import SpinalSNN, build_model
from spinal_hw.config import Config, NetworkConfig, load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "spinal_hw" / "configs"
# The shared recordings (LeRobot datasets) beside the checkout. SPINAL_HW_SHARED names another
# place: `make mutation` runs the tests from a copy of the project in mutants/, whose parent
# holds no shared/.
SHARED = Path(os.environ.get("SPINAL_HW_SHARED", ROOT.parent / "shared"))

# Property tests (tests/test_bad_input.py): `ci` is what `make test` runs, the same examples
# on every machine; `nightly` (`make fuzz`) draws ten times as many, new ones each run.
_SLOW_EXAMPLES = [HealthCheck.too_slow, HealthCheck.data_too_large,
                  HealthCheck.function_scoped_fixture]
settings.register_profile("ci", max_examples=24, derandomize=True, database=None,
                          deadline=None, suppress_health_check=_SLOW_EXAMPLES)
settings.register_profile("nightly", max_examples=240, deadline=None,
                          suppress_health_check=_SLOW_EXAMPLES)
settings.load_profile(os.environ.get("SPINAL_HW_HYPOTHESIS_PROFILE", "ci"))


def random_network(rng: np.random.Generator, **overrides) -> NetworkConfig:
    """A reduced-width network of the upstream topology with random options."""
    fields = dict(
        d_in=int(rng.integers(3, 40)), hidden=int(rng.integers(2, 48)),
        blocks=int(rng.integers(0, 4)), integrator=int(rng.integers(2, 40)),
        d_out=int(rng.integers(1, 8)), timesteps=int(rng.choice([1, 2, 4, 8])),
        residual=bool(rng.integers(0, 2)), layer_norm=bool(rng.integers(0, 2)),
    )
    fields.update(overrides)
    return NetworkConfig(**fields)


def energise(model: SpinalSNN, gain: float) -> SpinalSNN:
    """Scale the Linear weights so that reduced-width random networks actually spike."""
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.Linear):
                module.weight.mul_(gain)
    return model


def quantised(net: NetworkConfig, seed: int, numerics=None, gain: float = 3.0,
              calib: int = 64):
    """``(model, artifact)`` for ``net``: random weights, synthetic calibration latents."""
    model = energise(build_model(net, seed), gain)
    config = Config(network=net)
    if numerics:
        config = dataclasses.replace(config, numerics=dataclasses.replace(config.numerics,
                                                                          **numerics))
    x = synthetic_latents(calib, net.timesteps, net.d_in, seed)
    return model, quantize_model(model, config, x)


def saturating(artifact):
    """``artifact`` with its input layer pushed against the membrane rails: biases near the
    top, no leak, thresholds at the top, so that saturation counters must count."""
    top = 1 << (artifact.config.numerics.membrane_bits - 1)
    first = artifact.layers[0]
    hot = dataclasses.replace(
        first, bias=np.full_like(first.bias, top - 3),
        beta=np.full_like(first.beta, 1 << artifact.config.numerics.beta_frac_bits),
        threshold=np.full_like(first.threshold, top - 1))
    return dataclasses.replace(artifact, layers=(hot, *artifact.layers[1:]))


@pytest.fixture
def opened(monkeypatch) -> list[Path]:
    """Every path given to ``open()`` while the test runs, in order."""
    paths: list[Path] = []
    real_open = open

    def recording_open(file, *args, **kwargs):
        paths.append(Path(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr("builtins.open", recording_open)
    return paths


@pytest.fixture(scope="session")
def compact_config() -> Config:
    return load_config(CONFIGS / "compact.yaml")


@pytest.fixture(scope="session")
def trained_compact(compact_config):
    """The compact network fitted to the teacher task (trained-like statistics)."""
    from quantize.teacher import fit_teacher

    model = build_model(compact_config.network, 0)
    fit_teacher(model, 300, seed=0)
    return model
