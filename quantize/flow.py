"""The quantise flow: checkpoint + config + calibration latents -> artifact directory."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from quantize.latents import synthetic_latents
from quantize.spinal import UPSTREAM_PREFIX, SpinalSNN, build_model, load_state_dict_file
from spinal_hw.config import Config
from spinal_hw.errors import ConfigError
from spinal_hw.fsutil import check_output_dir

from .artifact import (
    ARTIFACT_WHAT,
    FLOAT_MODEL,
    Artifact,
    is_artifact_dir,
    load_artifact,
    save_artifact,
)
from .quantizer import load_latents, quantize_model
from .report import plot_report, quantization_report

__all__ = ["calibration_latents", "quantize_checkpoint", "quantize_to_directory",
           "untrained_artifact"]


def calibration_latents(config: Config, d_in: int, calib: str | Path | None
                        ) -> tuple[np.ndarray, np.ndarray, str]:
    """``(calibration set, evaluation set, description)`` for the quantiser and report.

    Without a file, both are synthetic (:func:`synthetic_latents`) with different seeds, so
    the report is measured on held-out latents. A file serves as both; its ``T`` must be
    the network's ``network.timesteps`` (a calibration on other windows would set the
    membrane formats for a network that never runs).
    """
    net = config.network
    if calib is not None:
        x = load_latents(calib, d_in, net.timesteps)
        return x, x, f"calibration latents {Path(calib).name}"
    num = config.numerics
    cal = synthetic_latents(num.calib_sequences, net.timesteps, d_in, num.calib_seed)
    ev = synthetic_latents(num.calib_sequences, net.timesteps, d_in, num.calib_seed + 1)
    return cal, ev, f"held-out synthetic latents (seed {num.calib_seed + 1})"


def quantize_checkpoint(checkpoint: str | Path, config: Config, out: str | Path,
                        calib: str | Path | None = None, *, force: bool = False,
                        inputs: Iterable[str | Path | None] = ()
                        ) -> tuple[Artifact, dict[str, Any]]:
    """Quantise ``checkpoint`` into the artifact directory ``out``; returns it and its report.

    Parameters
    ----------
    checkpoint : str or Path
        A spinal state_dict, or a whole policy's (the ``action_model.model.`` keys).
    config : Config
    out : str or Path
        The artifact directory, written atomically.
    calib : str or Path, optional
        ``.npy`` latents ``[N, network.timesteps, d_in]``; default synthetic ones.
    force : bool
        Replace an existing ``out`` that is not an artifact (passed to
        :func:`~quantize.artifact.save_artifact`).
    inputs : iterable of str, Path or None
        Other files the caller read (the config file): like ``checkpoint`` and ``calib``,
        ``out`` must not be one nor hold one.

    Raises
    ------
    OutputError
        ``out`` would replace an input or something that is not an artifact (see
        :func:`~quantize.artifact.save_artifact`); checked before the checkpoint is read.
    InputError
        Calibration latents of another shape than ``[N, network.timesteps, d_in]``.
    QuantizationError
        A trained value the formats cannot hold, naming ``checkpoint`` and its key.
    """
    checkpoint = Path(checkpoint)
    inputs = (checkpoint, calib, *inputs)
    # Before the work: replacing out would delete an input inside it (-o the checkpoint's
    # own directory).
    check_output_dir(out, owned=is_artifact_dir, force=force, what=ARTIFACT_WHAT,
                     inputs=inputs)
    state = load_state_dict_file(checkpoint)
    model = SpinalSNN.from_state_dict(state, config.network, source=str(checkpoint))
    config = config.with_network(model.net)
    cal, ev, described = calibration_latents(config, model.net.d_in, calib)
    digest = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    prefix = UPSTREAM_PREFIX if isinstance(state, dict) and any(
        str(k).startswith(UPSTREAM_PREFIX) for k in state) else ""
    return quantize_to_directory(model, config, cal, ev, described, out, provenance={
        "checkpoint": str(checkpoint), "checkpoint_sha256": digest,
        "calibration": described if calib is not None else "synthetic (numerics.calib_seed)"},
        source=str(checkpoint), key_prefix=prefix, force=force, inputs=inputs,
        calib_source=None if calib is None else str(calib))


def quantize_to_directory(model: SpinalSNN, config: Config, cal: np.ndarray, ev: np.ndarray,
                          described: str, out: str | Path, provenance: dict[str, Any], *,
                          source: str | None = None, key_prefix: str = "",
                          force: bool = False, inputs: Iterable[str | Path | None] = (),
                          calib_source: str | None = None
                          ) -> tuple[Artifact, dict[str, Any]]:
    """Quantise ``model`` on calibration latents ``cal``, report on ``ev`` (described as
    ``described``) and write the artifact with its report to ``out`` atomically.

    ``source`` and ``key_prefix`` name the checkpoint file and its key prefix in a
    :class:`~spinal_hw.errors.QuantizationError`, ``calib_source`` the file ``cal`` was
    read from when it cannot set the input scale; ``force`` replaces an ``out`` that is
    not an artifact, never one that is or holds one of ``inputs``.
    """
    artifact = quantize_model(model, config, cal, provenance=provenance, source=source,
                              key_prefix=key_prefix, calib_source=calib_source)
    report, plot = quantization_report(model, artifact, ev, described)

    def extra(root: Path) -> None:
        (root / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        plot_report(report, plot, root / "report.png")
        (root / FLOAT_MODEL).parent.mkdir(parents=True, exist_ok=True)
        torch.save(model.state_dict(), root / FLOAT_MODEL)

    save_artifact(artifact, Path(out), extra_files=extra, force=force, inputs=inputs)
    return load_artifact(out), report


def untrained_artifact(config: Config, seed: int = 0) -> Artifact:
    """The artifact ``make rtl`` builds: an upstream-initialised network of ``config``'s
    topology (``seed``), quantised on the config's synthetic calibration latents.

    ``spinal-hw estimate`` and ``size`` measure this design when given no ``--artifact``.

    Raises
    ------
    ConfigError
        A ``network`` section that leaves a width to the checkpoint (there is none here).
    """
    if not config.network.complete:
        raise ConfigError("section 'network' must give d_in, hidden, blocks, integrator "
                          "and d_out to estimate without --artifact")
    model = build_model(config.network, seed)
    cal, _, _ = calibration_latents(config, config.network.d_in, None)
    return quantize_model(model, config, cal)
