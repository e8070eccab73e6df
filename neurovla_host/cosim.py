"""Co-simulation of the whole policy on recorded trajectories (``spinal-hw cosim``).

Each recorded episode is replayed by the runtime's rules (:mod:`neurovla_host.runtime`,
:mod:`neurovla_host.replay`): the cortex on the camera frame every ``runtime.cortex_every``
steps, its tokens held in between, the cerebellum on the recorded state history every step,
and each refinement pass's latents sent to the accelerator under test (the generated Verilog
on Verilator by default). Replay is open loop, so no step waits for another's outputs:
:data:`~neurovla_host.replay.CHUNK` consecutive steps run at once (:func:`replay_chunk`),
each refinement pass one accelerator request for all of them. The golden model checks every
pass bit for bit on the latents the accelerator received, and the float policy gives the
actions the quantised hardware is measured against.

Without ``artifact`` the policy's spinal SNN is quantised first, calibrated on the float
policy's own latents on these episodes (``numerics.calib_sequences`` steps spread over
them), and the artifact is written to ``OUT/artifact``.

The summary also carries the co-simulated design (:func:`design_of`), its LUT, FF, BRAM and
DSP per family (the analytic model of :mod:`spinal_hw.resources`, or with ``synthesize``
Yosys through ``spinal-hw estimate``'s cache) and its energy per inference per family.

The data (:func:`cosimulate` returns the summary and the per-step rows) is kept apart from
its rendering (:func:`write_outputs`, :func:`plot_cosim`, :mod:`neurovla_host.report`).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from quantize.artifact import FLOAT_MODEL, Artifact, check_outside
from quantize.backends import Backend, Result, get_backend
from quantize.golden import GoldenModel
from spinal_hw.config import Config, NetworkConfig
from spinal_hw.errors import ArtifactError, InputError, SimulatorError
from spinal_hw.fsutil import atomic_file, check_output_dir, sibling_target

from .accelerators import make_accelerator
from .mapping import PolicyDataset
from .policy import NeuroVLAPolicy
from .replay import (
    CHUNK,
    DatasetWriteBack,
    RecordedEpisode,
    check_max_steps,
    load_episodes,
    recorded_histories,
)

__all__ = ["COSIM_OUTPUTS", "calibrate", "check_artifact", "check_raster_step", "cosimulate",
           "design_of", "is_cosim_output", "plot_cosim", "replay_chunk", "write_outputs"]

#: What ``cosim`` writes into its ``--out`` directory (figures by :func:`plot_cosim`, the
#: report by :func:`neurovla_host.report.write_report`).
COSIM_OUTPUTS = frozenset({"artifact", "sim", "steps.csv", "summary.json", "actions.png",
                           "cycles.png", "raster.png", "report.html", "report.md"})
#: The network fields an artifact must share with the policy it accelerates: all of them.
NETWORK_FIELDS = tuple(f.name for f in dataclasses.fields(NetworkConfig))


@torch.no_grad()
def calibrate(policy: NeuroVLAPolicy, config: Config, dataset: PolicyDataset,
              episodes: list[RecordedEpisode]) -> np.ndarray:
    """Latents ``[n, T, d_in]`` of the float policy (every pass) on evenly spread steps."""
    total = sum(e.steps for e in episodes)
    want = max(1, config.numerics.calib_sequences // config.policy.passes)
    stride = max(1, total // want)
    write_back = DatasetWriteBack(dataset)
    latents = []
    for ep in episodes:
        steps = np.arange(0, ep.steps, stride)
        tokens = ep.cortex_tokens(policy, steps)
        hist = recorded_histories(ep.data.states, steps, config.policy.history)
        passes = policy.act(tokens, torch.from_numpy(hist), None, write_back).tokens
        # Step by step, each step's passes one after the other.
        latents.append(torch.stack(passes, dim=1).flatten(0, 1).numpy())
    return np.concatenate(latents).astype(np.float32)


def is_cosim_output(path: Path) -> bool:
    """Whether the existing directory ``path`` is a previous ``cosim`` output, which a new
    run may replace: it has a ``summary.json``, or holds only what cosim writes (a run that
    died before its summary) and the hidden siblings of atomic writes."""
    if (path / "summary.json").is_file():
        return True
    for entry in path.iterdir():
        if entry.name not in COSIM_OUTPUTS and sibling_target(entry.name) not in COSIM_OUTPUTS:
            return False
    return True


def check_artifact(artifact: Artifact, policy: NeuroVLAPolicy, policy_source: str = "") -> None:
    """Refuse an artifact that was not quantised from ``policy``'s spinal SNN.

    A foreign artifact would run without error: the golden model checks the accelerator
    against the same artifact, so every step would be "bit-exact" while the actions are
    another network's. Two checks, both cheap and exact:

    * the network fields (:data:`NETWORK_FIELDS`: dimensions, ``timesteps``, the flags) of
      the artifact's config equal the policy's;
    * the artifact's float model (``float/spinal.pt``, the state_dict it was quantised
      from, whose sha256 :func:`~quantize.artifact.load_artifact` verified) equals the
      policy's spinal state_dict tensor for tensor. Re-quantising would also work but
      costs a calibration run and depends on the calibration latents; equal float weights
      with the artifact's own formats are what "quantised from this policy" means.

    Raises
    ------
    ArtifactError
        One line naming the artifact, the first differing field or key, and the policy.
    """
    where = artifact.path if artifact.path is not None else "the artifact"
    mine = policy.spinal.net
    theirs = artifact.config.network
    named = f" ({policy_source})" if policy_source else ""
    for name in NETWORK_FIELDS:
        a, b = getattr(theirs, name), getattr(mine, name)
        if a != b:
            raise ArtifactError(f"{where}: network.{name} is {a}, but the policy's spinal SNN"
                                f"{named} has {b}; quantise this policy or give its artifact")
    if artifact.path is None or not (artifact.path / FLOAT_MODEL).is_file():
        raise ArtifactError(f"{where}: no {FLOAT_MODEL} to check against the policy's spinal "
                            f"weights{named}; quantise this policy again")
    ref = artifact.load_float_model().state_dict()
    ours = policy.spinal.state_dict()
    for key in sorted(set(ref) | set(ours)):
        if key not in ref or key not in ours or ref[key].shape != ours[key].shape \
                or not torch.equal(ref[key], ours[key]):
            raise ArtifactError(f"{where}: was quantised from other spinal weights than the "
                                f"policy{named} (key '{key}' differs); quantise this policy "
                                f"or give its artifact")


def _check_options(episodes: Sequence[int], max_steps: int | None, sim_timeout_s: float,
                   raster_step: int | None = None) -> None:
    """The numeric options of :func:`cosimulate`, checked before anything runs (the range of
    ``raster_step`` once the episodes are read: :func:`check_raster_step`)."""
    check_max_steps(max_steps)
    r = raster_step
    if isinstance(r, bool) or (r is not None and (not isinstance(r, (int, np.integer))
                                                  or r < 0)):
        raise InputError(f"raster_step (--raster-step) must be an integer >= 0, or None for "
                         f"no raster, not {r!r}")
    t = sim_timeout_s
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t < math.inf:
        raise InputError(f"sim_timeout_s must be a positive number of seconds, not {t!r}")
    episodes = list(episodes)
    if not episodes:
        raise InputError("episodes (--episodes) must name at least one episode")
    for e in episodes:
        if isinstance(e, bool) or not isinstance(e, (int, np.integer)):
            raise InputError(f"episodes (--episodes) must be episode indices, not {e!r}")
    twice = sorted({e for e in episodes if episodes.count(e) > 1})
    if twice:
        raise InputError(f"episodes (--episodes): episode {twice[0]} is given twice")


def check_raster_step(raster_step: int | None, steps: int) -> None:
    """Refuse a ``raster_step`` (a row of ``steps.csv``) past the ``steps`` co-simulated
    steps: the raster would be another step's (``None``: no raster asked for).

    Raises
    ------
    InputError
        One line naming the option and the valid range.
    """
    if raster_step is not None and not 0 <= raster_step < steps:
        raise InputError(f"raster_step (--raster-step) must be a row of steps.csv, in [0, "
                         f"{steps - 1}] for the {steps} steps co-simulated, not {raster_step}")


def _step_count(dataset: PolicyDataset, episodes: Sequence[int], max_steps: int | None,
                eps: list[RecordedEpisode]) -> int:
    """The control steps a run of ``episodes`` co-simulates: ``eps`` loaded already, or
    (a parallel run, whose workers load them) each episode's recorded rows."""
    if eps:
        return sum(e.steps for e in eps)
    cap = math.inf if max_steps is None else max_steps
    return int(sum(min(cap, len(dataset.episode(e).states)) for e in episodes))


def _rows(ep: RecordedEpisode, steps: np.ndarray, chunk: _Chunk, clock_mhz: float,
          names: list[str]) -> list[dict[str, Any]]:
    """The ``steps.csv`` rows of one replayed chunk: a row per control step."""
    last = chunk.passes[-1]
    spikes = last.spike_counts.sum(axis=-1)
    cycles = chunk.cycles
    clipped = chunk.clipped.sum(axis=0)
    err = np.abs(chunk.actions - chunk.float_actions).reshape(len(steps), -1).max(axis=1)
    share = {key: value / len(steps) for key, value in chunk.timing.items()}
    rows = []
    for i, s in enumerate(steps):
        row: dict[str, Any] = {"episode": ep.data.index, "step": int(s),
                               "frame_index": int(ep.data.frame_index[s]),
                               "cortex_ran": int(s in ep.images),
                               "bit_exact": int(chunk.bit_exact[i]),
                               "cycles": None if cycles is None else int(cycles[i]),
                               "latency_ms": (None if cycles is None
                                              else cycles[i] / (clock_mhz * 1e3))}
        for p, inf in enumerate(chunk.passes):
            row[f"cycles_pass{p}"] = (int(inf.counters["cycles"][i])
                                      if "cycles" in inf.counters else None)
        for k, count in enumerate(spikes[i]):
            row[f"spikes_layer{k}"] = int(count)
        row["input_clipped"] = int(clipped[i])
        row["max_abs_vs_float"] = float(err[i])
        for k, name in enumerate(names):
            row[f"rtl.{name}"] = float(chunk.actions[i, 0, k])
            row[f"float.{name}"] = float(chunk.float_actions[i, 0, k])
            row[f"recorded.{name}"] = float(ep.data.actions[s, k])
        for key, value in share.items():
            row[f"time_{key}_s"] = value
        rows.append(row)
    return rows


def cosimulate(policy: NeuroVLAPolicy, config: Config, dataset: PolicyDataset,
               episodes: Sequence[int], backend: str, out: Path, *,
               artifact: Artifact | None = None, max_steps: int | None = None,
               progress: bool = True, sim_timeout_s: float = 600.0,
               policy_source: str = "", force: bool = False, synthesize: bool = False,
               cache_dir: Path | None = None, scheduler: Any = "local",
               raster_step: int | None = None, inputs: Iterable[str | Path | None] = ()
               ) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    """Co-simulate ``episodes`` of ``dataset``; returns ``(summary, rows, traces)``.

    ``traces`` holds what the figures need (per-step action chunks, the latents of each
    step's last pass). A simulator that dies ends the run early: the summary then has
    ``error`` and ``died_at_step`` and the rows hold the steps already done.

    Parameters
    ----------
    policy, config, dataset
        The float policy, its config and the recording.
    episodes : sequence of int
        At least one episode index, none twice.
    backend : str
        The accelerator under test (:func:`~neurovla_host.accelerators.make_accelerator`).
    out : Path
        Output directory (``artifact/``, ``sim/``; :func:`write_outputs` adds the rest). An
        existing directory that is not a cosim output (:func:`is_cosim_output`) is refused
        unless ``force``.
    artifact : Artifact, optional
        Quantised from this policy's spinal SNN (checked, :func:`check_artifact`);
        default: quantise it now into ``out/artifact``.
    max_steps : int, optional
        At least 1: control steps per episode at most; ``None`` runs whole episodes.
    sim_timeout_s : float
        Positive: the simulator's timeout per request.
    force : bool
        Replace an ``out`` that is not a cosim output.
    synthesize : bool
        The design's resources from Yosys (:func:`spinal_hw.resources.design_resources`,
        cached under ``cache_dir``, default ``spinal-hw estimate``'s ``build/estimate``),
        before the run, instead of the analytic model.
    scheduler : str, None or spinal_hw.executor.Pool
        Where the episodes run. ``"local"`` (the default), a single episode, or a machine
        of one core: one after another in this process, on one simulator. Otherwise a
        :class:`~spinal_hw.executor.Pool`, or a scheduler string
        (:func:`spinal_hw.executor.resolve_scheduler`: ``dask-local``, ``tcp://HOST:PORT``;
        ``None`` reads ``$SPINAL_HW_SCHEDULER``, and is ``"local"`` without it, not the
        executor's default: starting a local cluster costs more than the replay it would
        split) whose pool is opened once the artifact is ready: the episodes split into one
        group per worker, a task (and one simulator process) each (:func:`cosim_episodes`),
        merged in order exactly as the serial run produces them; only the timing columns
        (``time_*_s``) are each worker's own.
    raster_step : int, optional
        The step (row of ``steps.csv``) whose spike raster the caller will draw: checked
        to lie among the steps co-simulated once the episodes are read, before the
        calibration and the run (:func:`check_raster_step`).
    inputs : iterable of str, Path or None
        The other paths the caller read (the policy, the config, the mapping): ``out``
        must not be one, hold one or replace part of one, as the dataset's directory
        (:func:`spinal_hw.fsutil.check_output_dir`).

    Raises
    ------
    InputError
        An option out of range (checked before anything runs; ``raster_step`` before the
        calibration).
    ArtifactError
        ``artifact`` is not this policy's.
    OutputError
        ``out`` exists and is not a cosim output (without ``force``), is or lies inside
        ``artifact``'s directory, or is, holds or exists inside (and is not a cosim
        output) the dataset's directory or one of ``inputs``, ``force`` or not.
    EstimateError
        With ``synthesize``: Yosys is missing or fails.
    ExecutorError
        A bad, unreachable or workerless scheduler (before anything is written).
    """
    from spinal_hw.executor import Pool, machine_workers, open_pool, resolve_scheduler

    _check_options(episodes, max_steps, sim_timeout_s, raster_step)
    if artifact is not None:
        check_outside(out, artifact.path)
        check_artifact(artifact, policy, policy_source)
    # The dataset is read at every step: steps.csv or an artifact among its files, or in
    # place of its meta/, would leave it a dataset no command reads. (Not the artifact:
    # a run may write beside the artifact an earlier run left in OUT/artifact.)
    check_output_dir(out, owned=is_cosim_output, force=force, what="a cosim output directory",
                     inputs=(dataset.dataset.root, *inputs))
    if not isinstance(scheduler, Pool):
        # Without one named, here: worker processes, each sent the policy and starting a
        # simulator, cost more than the replay they split (the four NeuroVLA episodes took
        # 37 s on a local cluster of 2 and 16.6 s one after another).
        scheduler = resolve_scheduler(scheduler, default="local")
        if scheduler == "dask-local" and machine_workers() < 2:
            scheduler = "local"
    parallel = scheduler != "local" and len(episodes) > 1
    with contextlib.ExitStack() as stack:
        if parallel and not isinstance(scheduler, Pool):
            # Before the calibration: an unreachable scheduler costs nothing and writes
            # nothing.
            scheduler = stack.enter_context(
                open_pool(scheduler, workers=min(len(episodes), machine_workers())))
        return _cosimulate(policy, config, dataset, episodes, backend, out, artifact,
                           max_steps, progress, sim_timeout_s, policy_source, force,
                           synthesize, cache_dir, scheduler if parallel else None,
                           raster_step)


def _cosimulate(policy, config, dataset, episodes, backend, out, artifact, max_steps, progress,
                sim_timeout_s, policy_source, force, synthesize, cache_dir, pool,
                raster_step=None):
    """:func:`cosimulate` once its options are checked; ``pool`` is ``None`` for a serial
    run."""
    from quantize.flow import quantize_to_directory
    from quantize.spinal import UPSTREAM_PREFIX

    parallel = pool is not None
    torch.set_num_threads(config.runtime.torch_threads)
    # The workers load their own episodes; here only what the calibration or a serial run
    # reads.
    eps = (load_episodes(dataset, episodes, policy, config, max_steps)
           if artifact is None or not parallel else [])
    # Before the calibration and the run: the step count is known once the episodes are.
    if raster_step is not None:
        check_raster_step(raster_step, _step_count(dataset, episodes, max_steps, eps))
    if artifact is None:
        cal = calibrate(policy, config, dataset, eps)
        artifact, _ = quantize_to_directory(
            policy.spinal, config, cal, cal,
            f"float-policy latents on episodes {list(episodes)}", out / "artifact",
            provenance={"policy": policy_source,
                        "calibration": f"float-policy latents, episodes {list(episodes)}"},
            source=policy_source or None, key_prefix=UPSTREAM_PREFIX, force=force)
    from spinal_hw.params import HardwareParams
    from spinal_hw.resources import design_resources

    hw = HardwareParams.from_artifact(artifact)
    # Before the run: a synthesis that fails costs no co-simulation.
    resources = design_resources(hw, synthesize=synthesize, cache_dir=cache_dir)
    clock = artifact.config.array.clock_mhz
    control_hz = config.runtime.control_hz or dataset.dataset.fps
    if not parallel:
        total = sum(e.steps for e in eps)
        bar = _progress(total, progress, f"cosim {backend}")
        try:
            rows, traces, error = _run_episodes(policy, config, dataset, eps, backend, artifact,
                                                out / "sim", sim_timeout_s, bar)
        finally:
            bar.close()
    else:
        rows, traces, error = _run_parallel(policy, config, dataset, list(episodes), backend,
                                            artifact, max_steps, sim_timeout_s, pool, progress)
    summary = _summary(rows, traces, artifact, backend, clock, control_hz, dataset,
                       list(episodes), policy_source)
    summary["design"] = design_of(hw)
    summary.update(resources)
    if traces["passes"] and all("cycles" in p.counters for p in traces["passes"]):
        summary["energy_per_family"] = _energy(hw, traces["passes"], config.policy.passes)
        # The Xilinx 7-series figures, as before the other families were added.
        summary["energy"] = summary["energy_per_family"]["xilinx7"]
    if traces["passes"] and all(p.sat_current is not None for p in traces["passes"]):
        summary["saturations"] = _saturations(traces["passes"])
    if rows and "state.wrench" in dataset.dataset.features:
        summary.update(_reflex(dataset, list(episodes), rows, clock))
    if error:
        summary.update(error)
    return summary, rows, traces


@dataclasses.dataclass
class _Chunk:
    """Consecutive control steps of one episode, replayed at once (:func:`replay_chunk`).

    Attributes
    ----------
    passes : list of Result
        The accelerator's result of each refinement pass, one inference per step.
    latents : list of ndarray
        Each pass's latents ``[n, T, d_in]`` as the accelerator received them.
    actions, float_actions : ndarray
        ``[n, T, d_out]``: the last pass's actions from the accelerator, and the float
        policy's (float spinal SNN, its own refinement) on the same observations.
    bit_exact : ndarray
        ``[n]``: every pass of the step equal to the golden model (actions, spike counts).
    clipped : ndarray
        ``[passes, n]``: latent elements the input quantiser clipped, per inference.
    timing : dict of str to float
        Wall seconds of the chunk: ``cortex``, ``cerebellum``, ``accelerator``,
        ``reference``, ``float_policy`` and ``total``.
    """

    passes: list[Result]
    latents: list[np.ndarray]
    actions: np.ndarray
    float_actions: np.ndarray
    bit_exact: np.ndarray
    clipped: np.ndarray
    timing: dict[str, float]

    @property
    def cycles(self) -> np.ndarray | None:
        """``[n]`` accelerator cycles of each step (its passes run one after the other), or
        ``None`` from a backend that does not count them."""
        if not all("cycles" in p.counters for p in self.passes):
            return None
        return np.sum([p.counters["cycles"] for p in self.passes], axis=0)


@torch.no_grad()
def replay_chunk(policy: NeuroVLAPolicy, accelerator: Backend, reference: Backend,
                 episode: RecordedEpisode, steps: np.ndarray, write_back) -> _Chunk:
    """Replay control ``steps`` of ``episode`` at once, by the runtime's rules.

    Each step sees what :class:`~neurovla_host.runtime.PolicyRuntime` would give it: the
    cortex tokens of the last cortex step
    (:meth:`~neurovla_host.replay.RecordedEpisode.cortex_tokens`), the recorded state history,
    and between refinement passes its own actions written back. Replay is open loop, so no
    step depends on another's outputs, and the steps run as one batch: each refinement pass
    is one accelerator request of ``len(steps)`` inferences, the golden model checks both
    passes in one call on the latents the accelerator received, and the float policy runs on
    the same observations. The results are the step-by-step runtime's up to float rounding of
    batched matrix products in torch (the latents within 1e-5, ``tests/test_cosim.py``); the
    accelerator is checked bit for bit on what it received either way.

    Raises
    ------
    SimulatorError
        The accelerator died or stopped answering; no step of the chunk is kept.
    """
    t0 = time.perf_counter()
    timing = dict.fromkeys(("cortex", "cerebellum", "accelerator", "reference",
                            "float_policy"), 0.0)
    n = len(steps)
    start = time.perf_counter()
    tokens = episode.cortex_tokens(policy, steps)
    timing["cortex"] = time.perf_counter() - start
    history = torch.from_numpy(recorded_histories(episode.data.states, steps,
                                                  policy.config.policy.history))
    passes: list[Result] = []
    sent: list[np.ndarray] = []

    def spinal(modulated: torch.Tensor) -> torch.Tensor:
        latents = np.ascontiguousarray(modulated.numpy(), dtype=np.float32)
        start = time.perf_counter()
        result = accelerator.infer(latents)
        timing["accelerator"] += time.perf_counter() - start
        passes.append(result)
        sent.append(latents)
        return torch.from_numpy(np.asarray(result.actions, dtype=np.float32))

    start = time.perf_counter()
    refined = policy.act(tokens, history, spinal, write_back)
    timing["cerebellum"] = time.perf_counter() - start - timing["accelerator"]
    start = time.perf_counter()
    ref = reference.infer(np.concatenate(sent))
    exact = np.ones(n, dtype=bool)
    for p, result in enumerate(passes):
        mine = slice(p * n, (p + 1) * n)
        exact &= _rows_equal(ref.actions_int[mine], result.actions_int)
        exact &= _rows_equal(ref.spike_counts[mine], result.spike_counts)
    clipped = np.stack([reference.golden.input_clipped(lat) for lat in sent])
    timing["reference"] = time.perf_counter() - start
    start = time.perf_counter()
    float_actions = policy.act(tokens, history, None, write_back).actions[-1].numpy()
    timing["float_policy"] = time.perf_counter() - start
    timing["total"] = time.perf_counter() - t0
    return _Chunk(passes, sent, refined.actions[-1].numpy(), float_actions, exact, clipped,
                  timing)


def _rows_equal(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[n]``: whether row ``i`` of ``a`` equals row ``i`` of ``b`` everywhere."""
    return (np.asarray(a) == np.asarray(b)).reshape(len(a), -1).all(axis=1)


def _run_episodes(policy: NeuroVLAPolicy, config: Config, dataset: PolicyDataset,
                  eps: list[RecordedEpisode], backend: str, artifact: Artifact, work_dir: Path,
                  sim_timeout_s: float, bar) -> tuple[list, dict[str, Any], dict | None]:
    """Co-simulate ``eps`` one after another on one accelerator (one simulator process),
    :data:`~neurovla_host.replay.CHUNK` steps at a time (:func:`replay_chunk`);
    ``(rows, traces, error)``, ``error`` set when the simulator died (the rows hold the
    chunks done before).
    """
    golden = get_backend("golden")(artifact)
    accel = make_accelerator(backend, artifact, capacity=CHUNK, timeout_s=sim_timeout_s,
                             work_dir=work_dir)
    clock = artifact.config.array.clock_mhz
    rows: list[dict[str, Any]] = []
    traces: dict[str, Any] = {"actions": [], "float_actions": [], "latents": [],
                              "passes": []}
    error = None
    write_back = DatasetWriteBack(dataset)
    try:
        for ep in eps:
            for lo in range(0, ep.steps, CHUNK):
                steps = np.arange(lo, min(lo + CHUNK, ep.steps))
                try:
                    chunk = replay_chunk(policy, accel, golden, ep, steps, write_back)
                except SimulatorError as err:
                    error = {"error": str(err), "died_at_step": len(rows),
                             "died_at": {"episode": ep.data.index, "step": lo}}
                    break
                rows += _rows(ep, steps, chunk, clock, dataset.action_names)
                traces["actions"] += list(chunk.actions)
                traces["float_actions"] += list(chunk.float_actions)
                traces["latents"] += [lat[None] for lat in chunk.latents[-1]]
                traces["passes"] += chunk.passes
                bar.update(len(steps))
            if error:
                break
    finally:
        accel.close()
    return rows, traces, error


def cosim_episodes(policy: NeuroVLAPolicy, config: Config, dataset: PolicyDataset,
                   episodes: list[int], backend: str, artifact: Artifact,
                   max_steps: int | None, sim_timeout_s: float
                   ) -> tuple[list, dict[str, Any], dict | None]:
    """Some episodes, one after another on one accelerator, where this runs (a worker of
    :func:`cosimulate`'s pool): ``(rows, traces, error)`` of :func:`_run_episodes`.

    The simulator works in a scratch directory of the worker, removed afterwards (its
    Verilator build is cached by content, :mod:`sim.runner`); the dataset's files must be
    readable there at the client's path.
    """
    import tempfile

    torch.set_num_threads(config.runtime.torch_threads)
    eps = load_episodes(dataset, episodes, policy, config, max_steps)
    with tempfile.TemporaryDirectory(prefix="spinal-cosim-") as tmp:
        return _run_episodes(policy, config, dataset, eps, backend, artifact, Path(tmp) / "sim",
                             sim_timeout_s, _NoBar())


def _run_parallel(policy: NeuroVLAPolicy, config: Config, dataset: PolicyDataset,
                  episodes: list[int], backend: str, artifact: Artifact,
                  max_steps: int | None, sim_timeout_s: float, pool, progress: bool
                  ) -> tuple[list, dict[str, Any], dict | None]:
    """The episodes in ``pool.workers`` consecutive groups, a task (and one simulator
    process) each (:func:`cosim_episodes`), merged in the order of ``episodes`` exactly as
    the serial run produces them: that run stops at the first episode whose simulator died,
    so the episodes after it are dropped."""
    from spinal_hw.executor import run_tasks

    # One group per worker: a simulator session costs a start (the design generated and
    # its build looked up), so each worker starts one, not one per episode.
    n = max(1, min(len(episodes), pool.workers))
    size = -(-len(episodes) // n)
    groups = [episodes[k:k + size] for k in range(0, len(episodes), size)]
    tasks = [(f"episodes {','.join(map(str, g))}",
              (cosim_episodes, policy, config, dataset, g, backend, artifact, max_steps,
               sim_timeout_s)) for g in groups]
    parts = run_tasks(pool, _call, tasks, what=f"cosim {backend}", progress=progress)
    rows: list[dict[str, Any]] = []
    traces: dict[str, Any] = {"actions": [], "float_actions": [], "latents": [],
                              "passes": []}
    for part_rows, part_traces, part_error in parts:
        done = len(rows)
        rows += part_rows
        for key in traces:
            traces[key] += part_traces[key]
        if part_error:
            return rows, traces, {**part_error, "died_at_step": done + part_error["died_at_step"]}
    return rows, traces, None


def _call(fn, *args):
    """``fn(*args)``: the task of :func:`_run_parallel` (the function travels with it)."""
    return fn(*args)


def _reflex(dataset: PolicyDataset, episodes: list[int], rows: list[dict[str, Any]],
            clock: float) -> dict[str, Any]:
    """Withdrawal reflexes of the co-simulated policy (:mod:`neurovla_host.reflex`): from each
    recorded wrench spike to the first RTL action moving away along the contact normal,
    plus the accelerator's own latency at that step."""
    from .reflex import reflex_latencies

    names = dataset.action_names
    pos = [names.index(f"delta_eef_position[{k}]") for k in range(3)]
    contacts = []
    for index in episodes:
        mine = [r for r in rows if r["episode"] == index]
        if not mine:
            continue
        n = len(mine)
        wrench = dataset.dataset.read_columns(index, ["state.wrench"])["state.wrench"]
        norm = np.array([[r[f"rtl.{a}"] for a in names] for r in mine])
        delta = dataset.unnormalize_actions(norm)[:, pos]
        times = np.arange(n, dtype=np.float64) / dataset.dataset.fps
        for hit in reflex_latencies(times, wrench[:n], delta):
            entry = {"episode": index, "onset_step": hit.onset_index,
                     "peak_force_n": hit.peak_force, "latency_ms": None}
            if hit.response_index is not None:
                step = mine[hit.response_index]
                accel_ms = step["cycles"] / (clock * 1e3) if step["cycles"] is not None else 0.0
                entry["latency_ms"] = (hit.response_time - hit.onset_time) * 1e3 + accel_ms
            contacts.append(entry)
    answered = [c["latency_ms"] for c in contacts if c["latency_ms"] is not None]
    return {"reflex_contacts": contacts,
            # The worst contact; a contact the policy never withdrew from has no latency.
            "reflex_latency_ms": (max(answered) if contacts and len(answered) == len(contacts)
                                  else None),
            "reflex_missed": len(contacts) - len(answered)}


def _saturations(passes: list[Result]) -> dict[str, Any]:
    """The accelerator's saturation counters over every inference of the run: the synaptic
    current and the membrane per layer, the output words, and their total."""
    current = np.sum([p.sat_current for p in passes], axis=0).astype(int).tolist()
    membrane = np.sum([p.sat_membrane for p in passes], axis=0).astype(int).tolist()
    output = int(sum(p.sat_output for p in passes))
    return {"current": current, "membrane": membrane, "output": output,
            "total": sum(current) + sum(membrane) + output}


def _energy(hw, passes: list, per_step: int) -> dict[str, dict[str, Any]]:
    """Energy per inference per family (:data:`spinal_hw.resources.SUMMARY_FAMILIES`) from the
    accelerator's counters, and per control step (``per_step`` inferences)."""
    from spinal_hw.energy import energy_per_family
    from spinal_hw.resources import SUMMARY_FAMILIES

    counters = {k: np.concatenate([p.counters[k] for p in passes])
                for k in ("cycles", "weight_reads", "accumulates")}
    counters["spike_counts"] = np.concatenate([p.spike_counts for p in passes])
    out = energy_per_family(hw, counters, SUMMARY_FAMILIES)
    for energy in out.values():
        energy["energy_uj_per_control_step"] = energy["energy_uj"] * per_step
    return out


def design_of(hw) -> dict[str, Any]:
    """The co-simulated design as plain data: the network, the array, the dataflow and where
    the weights live (on chip, or read through the external-memory port)."""
    net, array = hw.net, hw.array
    design: dict[str, Any] = {
        "network": {k: getattr(net, k) for k in ("d_in", "hidden", "blocks", "integrator",
                                                 "d_out", "timesteps", "residual",
                                                 "layer_norm")},
        "layers": [[layer.n_in, layer.n_out] for layer in hw.layers],
        "rows": hw.rows, "columns": array.columns, "pes": hw.rows * array.columns,
        "dataflow": array.dataflow, "clock_mhz": array.clock_mhz,
        "weight_bits_total": hw.weight_bits_total,
        "weight_budget_kbit": array.weight_budget_kbit,
        "weights": hw.weight_store,
    }
    if hw.external_weights:
        design.update({"external_bus_bits": array.external_bus_bits,
                       "external_latency": array.external_latency,
                       "beats_per_row": hw.beats_per_row})
    if hw.artifact.path is not None:
        design["artifact"] = str(hw.artifact.path)
    return design


def _summary(rows, traces, artifact: Artifact, backend: str, clock: float, control_hz: float,
             dataset: PolicyDataset, episodes: list[int], policy_source: str) -> dict[str, Any]:
    steps = len(rows)
    period = 1e3 / control_hz
    exact = int(sum(r["bit_exact"] for r in rows))
    summary: dict[str, Any] = {
        "backend": backend, "dataset": str(dataset.dataset.root), "episodes": episodes,
        "policy": policy_source, "steps": steps, "bit_exact_steps": exact,
        "bit_exact": bool(steps) and exact == steps,
        "clock_mhz": clock, "control_hz": control_hz, "control_period_ms": period,
        "missing_channels": list(dataset.missing_channels),
    }
    if steps:
        act = np.stack(traces["actions"])
        ref = np.stack(traces["float_actions"])
        rec = np.array([[r[f"recorded.{n}"] for n in dataset.action_names] for r in rows])
        summary["action_rmse_quant_vs_float"] = float(np.sqrt(np.mean((act - ref) ** 2)))
        summary["action_max_abs_quant_vs_float"] = float(np.abs(act - ref).max())
        summary["action_rmse_float_vs_recorded"] = float(np.sqrt(np.mean(
            (ref[:, 0] - rec) ** 2)))
        cycles = [r["cycles"] for r in rows if r["cycles"] is not None]
        if cycles:
            latency = float(np.max(cycles) / (clock * 1e3))
            summary.update({
                "cycles_mean": float(np.mean(cycles)), "cycles_max": int(np.max(cycles)),
                "latency_ms_at_clock": latency,
                "latency_ms_mean": float(np.mean(cycles) / (clock * 1e3)),
                "fits_control_period": bool(latency <= period),
                "latency_share_of_period": latency / period,
            })
        summary["input_clipped"] = int(sum(r["input_clipped"] for r in rows))
        summary["time_split_s"] = {key: float(sum(r[f"time_{key}_s"] for r in rows))
                                   for key in ("cortex", "cerebellum", "accelerator",
                                               "reference", "float_policy", "total")}
        summary["cortex_calls"] = int(sum(r["cortex_ran"] for r in rows))
    return summary


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, enabled: bool, what: str):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=what, unit="step", file=sys.stderr,
                disable=not sys.stderr.isatty() and total < 200, mininterval=1.0)


def write_outputs(out: Path, summary: dict[str, Any], rows: list[dict[str, Any]], *,
                  force: bool = False) -> None:
    """``steps.csv`` (one row per control step) and ``summary.json``, each atomically.

    An existing ``out`` that is not a cosim output (:func:`is_cosim_output`) is refused
    with an :class:`~spinal_hw.errors.OutputError` unless ``force``.
    """
    out = check_output_dir(out, owned=is_cosim_output, force=force,
                           what="a cosim output directory")
    fields = list(dict.fromkeys(k for r in rows for k in r)) if rows else ["episode", "step"]

    def write_csv(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            for r in rows:
                writer.writerow({k: ("" if v is None else v) for k, v in r.items()})

    atomic_file(out / "steps.csv", write_csv)
    # summary.json last: its presence marks the directory as a (complete) cosim output.
    atomic_file(out / "summary.json",
                lambda tmp: tmp.write_text(json.dumps(summary, indent=2) + "\n"))


def plot_cosim(out: Path, rows: list[dict[str, Any]], traces: dict[str, Any],
               action_names: list[str], golden: GoldenModel | None = None,
               raster: tuple[np.ndarray, int] | None = None) -> list[Path]:
    """Figures: actions over time (float policy, RTL and the recorded action the policy
    imitates), cycles per step, and (given the golden model and one step's latents) the spike
    raster of that step. Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    if not rows:
        return written
    episodes = sorted({r["episode"] for r in rows})
    first = [i for i, r in enumerate(rows) if r["episode"] == episodes[0]]
    cols = 2
    nrows = math.ceil(len(action_names) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(10, 2.0 * nrows), sharex=True,
                             squeeze=False)
    for k, name in enumerate(action_names):
        ax = axes[k // cols][k % cols]
        ax.plot([rows[i]["step"] for i in first], [rows[i][f"float.{name}"] for i in first],
                label="float policy", lw=1.2)
        ax.plot([rows[i]["step"] for i in first], [rows[i][f"rtl.{name}"] for i in first],
                label="RTL", lw=0.8, ls="--")
        if f"recorded.{name}" in rows[first[0]]:
            ax.plot([rows[i]["step"] for i in first],
                    [rows[i][f"recorded.{name}"] for i in first],
                    label="recorded (imitated)", lw=0.8, color="0.45", alpha=0.8, zorder=1)
        ax.set_title(name, fontsize=8)
    for k in range(len(action_names), nrows * cols):
        axes[k // cols][k % cols].axis("off")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"episode {episodes[0]}: first action of each chunk, float policy vs RTL, "
                 "and the recorded action")
    fig.tight_layout()
    written.append(out / "actions.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3))
    for e in episodes:
        idx = [i for i, r in enumerate(rows) if r["episode"] == e and r["cycles"] is not None]
        ax.plot([rows[i]["step"] for i in idx], [rows[i]["cycles"] for i in idx],
                label=f"episode {e}", lw=0.8)
    ax.set_xlabel("control step")
    ax.set_ylabel("accelerator cycles per step")
    ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(out / "cycles.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    if golden is not None and raster is not None:
        latents, step = raster
        xq, _ = golden.quantize_input(latents)
        res = golden(xq)
        spiking = [r for r in res.layers if r.spk is not None]
        fig, axes = plt.subplots(1, len(spiking), figsize=(3.2 * len(spiking), 3.2),
                                 squeeze=False)
        for ax, layer in zip(axes[0], spiking, strict=True):
            t, n = np.nonzero(layer.spk[0])
            ax.scatter(n, t, s=4, marker="|")
            ax.set_title(f"{layer.name}: {int(layer.spk[0].sum())} spikes", fontsize=8)
            ax.set_xlabel("neuron")
            ax.set_ylabel("time step")
            ax.set_ylim(-0.5, layer.spk.shape[1] - 0.5)
        fig.suptitle(f"spike raster, control step {step} (last refinement pass)")
        fig.tight_layout()
        written.append(out / "raster.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    return written
