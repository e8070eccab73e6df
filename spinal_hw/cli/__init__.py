"""The ``spinal-hw`` command line.

Every sub-command reads the same :class:`~spinal_hw.config.Config`; user errors are one line
on stderr and exit status 2 (see :mod:`spinal_hw.errors`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import sim.backends  # noqa: F401  (registers the RTL backends)
from neurovla_host.recorder import DEFAULT_SAMPLE
from quantize.backends import backend_names

from ..config import DATAFLOWS, WEIGHT_PLACEMENTS, load_config
from ..errors import InputError, SpinalError, one_line

__all__ = ["main"]

#: The backends ``run`` and ``cosim`` accept and the RTL ones (simulators) ``verify`` and
#: ``size`` accept: the one registry's (importing sim.backends registers the RTL ones).
BACKEND_NAMES = backend_names()
RTL_BACKEND_NAMES = backend_names(rtl=True)


def _is_npy(path: Path) -> bool:
    """An ``.npy`` array file (by its magic), what ``latents`` and ``policy-latents`` write."""
    with open(path, "rb") as f:
        return f.read(6) == b"\x93NUMPY"


def _zip_names(path: Path) -> list[str]:
    import zipfile

    if not zipfile.is_zipfile(path):
        return []
    with zipfile.ZipFile(path) as z:
        return z.namelist()


def _is_run_result(path: Path) -> bool:
    """An ``.npz`` run result, what ``run`` writes."""
    return "actions_int.npy" in _zip_names(path)


def _is_torch_checkpoint(path: Path) -> bool:
    """A ``torch.save`` file (a zip archive holding ``data.pkl``), what ``init`` writes."""
    return any(name.endswith("/data.pkl") for name in _zip_names(path))


def _save_npy(out: str, array: np.ndarray, force: bool) -> None:
    from ..fsutil import atomic_save

    atomic_save(out, lambda f: np.save(f, array), owned=_is_npy, force=force,
                what="an .npy array")


def _cmd_init(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from neurovla_host.policy import build_policy
    from quantize.spinal import build_model
    from quantize.teacher import fit_teacher

    from ..fsutil import atomic_save, check_output_file

    config = load_config(args.config)
    if not config.network.complete:
        raise SpinalError(f"{args.config}: section 'network' must give d_in, hidden, blocks, "
                          "integrator and d_out to build a model")
    out = check_output_file(args.output, owned=_is_torch_checkpoint, force=args.force,
                            what="a torch checkpoint")
    if args.policy:
        config = dataclasses.replace(
            config, policy=dataclasses.replace(config.policy, seed=args.seed))
        policy = build_policy(config)
        model = policy.spinal
    else:
        model = build_model(config.network, args.seed)
    losses = fit_teacher(model, args.teacher_steps, args.seed) if args.teacher_steps else []
    if args.policy:
        state = policy.state_dict()
    else:
        state = {f"action_model.model.{k}": v for k, v in model.state_dict().items()}
    atomic_save(out, lambda f: torch.save(state, f), owned=_is_torch_checkpoint,
                force=args.force, what="a torch checkpoint")
    summary = {"checkpoint": args.output, "policy": args.policy, "seed": args.seed,
               "teacher_steps": args.teacher_steps,
               "loss_first": losses[0] if losses else None,
               "loss_last": losses[-1] if losses else None}
    print(json.dumps(summary))
    return 0


def _cmd_latents(args: argparse.Namespace) -> int:
    from quantize.latents import synthetic_latents

    config = load_config(args.config)
    if config.network.d_in is None:
        raise SpinalError(f"{args.config}: field 'network.d_in' is needed to draw latents")
    steps = args.steps or config.network.timesteps
    x = synthetic_latents(args.n, steps, config.network.d_in, args.seed)
    _save_npy(args.output, x, args.force)
    print(json.dumps({"latents": args.output, "shape": list(x.shape)}))
    return 0


def _cmd_quantize(args: argparse.Namespace) -> int:
    from quantize.flow import quantize_checkpoint
    from quantize.report import format_report

    config = load_config(args.config)
    artifact, report = quantize_checkpoint(args.checkpoint, config, args.output, args.calib,
                                           force=args.force)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_report(report))
        print(f"artifact written to {artifact.path} (report.json, report.png)")
    return 0


def _array_override(args: argparse.Namespace, artifact):
    """The artifact's array parameters, or those of ``--config`` when given."""
    return load_config(args.config).array if args.config else artifact.config.array


def _cmd_run(args: argparse.Namespace) -> int:
    from quantize.artifact import load_artifact
    from quantize.backends import run_backend
    from quantize.quantizer import load_latents

    from ..fsutil import atomic_save, check_output_file

    artifact = load_artifact(args.artifact)
    check_output_file(args.output, owned=_is_run_result, force=args.force,
                      what="a run result (.npz)")
    latents = load_latents(args.latents, artifact.layers[0].n_in,
                           artifact.config.network.timesteps)
    run = run_backend(args.backend, artifact, latents, array=_array_override(args, artifact),
                      keep_build=args.keep_build)
    result = {**run.arrays(), "backend": np.array(args.backend)}
    atomic_save(args.output, lambda f: np.savez(f, **result), owned=_is_run_result,
                force=args.force, what="a run result (.npz)")
    summary = {"backend": args.backend, "output": args.output,
               "sequences": int(latents.shape[0]), "timesteps": int(latents.shape[1]),
               "spike_rate_per_layer": (result["spike_counts"].mean(axis=(0, 2))
                                        / np.array([layer.n_out
                                                    for layer in artifact.spiking_layers])
                                        ).round(4).tolist(),
               "saturations": int(result["sat_current"].sum() + result["sat_membrane"].sum()
                                  + result["sat_output"]),
               "input_clipped": int(result["input_clipped"])}
    print(json.dumps(summary))
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from quantize.artifact import load_artifact
    from spinal_hw.generate import generate

    artifact = load_artifact(args.artifact)
    info = generate(artifact, Path(args.output), _array_override(args, artifact),
                    force=args.force)
    print(json.dumps({"output": args.output, "top": info["top"],
                      "weight_bits_total": info["weight_bits_total"],
                      "parameters": info["parameters"]}))
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from quantize.artifact import load_artifact
    from quantize.golden import GoldenModel
    from quantize.latents import synthetic_latents
    from sim.backends import run_rtl
    from spinal_hw.cycle_model import expected_counters, performance
    from spinal_hw.params import HardwareParams

    artifact = load_artifact(args.artifact)
    array = _array_override(args, artifact)
    hw = HardwareParams.from_artifact(artifact, array)
    golden = GoldenModel(artifact)
    net = artifact.config.network
    xq, _ = golden.quantize_input(synthetic_latents(args.vectors, net.timesteps,
                                                    artifact.layers[0].n_in, args.seed))
    if args.waves:
        if not 0 <= args.vector < args.vectors:
            raise SpinalError(f"--vector must be in [0, {args.vectors - 1}], not {args.vector}")
        # One chosen vector, with a waveform: the view a designer opens in GTKWave or Surfer.
        xq = xq[args.vector:args.vector + 1]
    ref = golden(xq)
    run = run_rtl(args.sim, artifact, xq, array, waves=args.waves, keep_build=args.keep_build)
    expect = expected_counters(hw, ref)
    action_mismatch = int(np.count_nonzero(run.actions_int != ref.actions_int))
    spike_mismatch = int(np.count_nonzero(run.counters["spike_counts"] != ref.spike_counts))
    cycles = run.counters["cycles"]
    perf = performance(hw, expect_active(ref), np.stack([r.nonzero_inputs for r in ref.layers],
                                                        axis=1))
    out = {
        "sim": args.sim, "vectors": len(xq),
        "bit_exact": action_mismatch == 0 and spike_mismatch == 0,
        "mismatches": action_mismatch + spike_mismatch,
        "action_mismatches": action_mismatch, "spike_count_mismatches": spike_mismatch,
        "counters_exact": all(np.array_equal(run.counters[k], v) for k, v in expect.items()),
        "cycle_model_exact": bool(np.array_equal(cycles, expect["cycles"])),
        "cycles_min": int(cycles.min()), "cycles_mean": float(cycles.mean()),
        "cycles_max": int(cycles.max()),
        "latency_ms_at_clock": float(cycles.mean() / (array.clock_mhz * 1e3)),
        "clock_mhz": array.clock_mhz,
        "pes": perf["pes"], "utilisation": perf["utilisation"],
        "utilisation_spiking_layers": perf["utilisation_spiking_layers"],
        "cycles_over_roofline": perf["cycles_over_roofline"],
        "waves": args.waves,
    }
    from neurovla_host.report import resource_lines
    from spinal_hw.energy import energy_per_family, energy_per_inference
    from spinal_hw.resources import SUMMARY_FAMILIES, design_resources

    # Energy of the RTL's own event counters (equal to the golden model's, checked above).
    out["energy"] = energy_per_inference(hw, run.counters, args.family)
    out["energy_uj"] = out["energy"]["energy_uj"]
    out["energy_per_family"] = energy_per_family(hw, run.counters, SUMMARY_FAMILIES)
    # LUT, FF, BRAM, DSP of the verified design: the analytic model, or Yosys (cached).
    out.update(design_resources(hw, synthesize=args.synthesize))
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            if key not in ("resources", "energy_per_family"):
                print(f"{key:>28}: {value}")
        for label, text in resource_lines(out):
            print(f"{label:>28}: {text}")
    return 0 if out["bit_exact"] and out["cycle_model_exact"] else 1


def _cmd_estimate(args: argparse.Namespace) -> int:
    from quantize.artifact import load_artifact
    from spinal_hw.estimate import estimate, format_estimate, untrained_artifact
    from spinal_hw.params import HardwareParams

    config = load_config(args.config)
    artifact = load_artifact(args.artifact) if args.artifact else untrained_artifact(config)
    import dataclasses

    array = config.array
    if args.columns is not None:
        array = dataclasses.replace(array, columns=args.columns)
    if args.dataflow is not None:
        array = dataclasses.replace(array, dataflow=args.dataflow)
    hw = HardwareParams.from_artifact(artifact, array)
    families = tuple(f.strip() for f in args.families.split(",") if f.strip())
    result = estimate(hw, families, None if args.no_fmax else args.device, args.cache,
                      args.vectors)
    result["design"]["config"] = args.config
    result["design"]["artifact"] = args.artifact or "untrained network (seed 0) of --config"
    print(json.dumps(result) if args.json else format_estimate(result))
    return 0


def _cmd_size(args: argparse.Namespace) -> int:
    import dataclasses

    from quantize.artifact import load_artifact
    from quantize.golden import GoldenModel
    from quantize.latents import synthetic_latents
    from quantize.quantizer import load_latents
    from spinal_hw.config import ArrayConfig
    from spinal_hw.cycle_model import expected_counters
    from spinal_hw.estimate import device, untrained_artifact
    from spinal_hw.fsutil import atomic_directory, check_output_dir
    from spinal_hw.params import HardwareParams
    from spinal_hw.size import activity, plot_pareto, search

    config = load_config(args.config)
    out = check_output_dir(args.out, owned=_is_size_output, force=args.force,
                           what="a size sweep (size.json)")
    if args.clock_mhz is not None:
        config = dataclasses.replace(config, array=dataclasses.replace(
            config.array, clock_mhz=args.clock_mhz))
    dev = device(args.device) if args.device else None
    family = dev["family"] if dev else args.family
    artifact = load_artifact(args.artifact) if args.artifact else untrained_artifact(config)
    if args.activity:
        act = activity(artifact, "golden",
                       latents=load_latents(args.activity, artifact.layers[0].n_in,
                                            artifact.config.network.timesteps))
        described = f"golden model on {args.activity} (slowest vector)"
    elif args.spike_rate is not None:
        act = activity(artifact, "rate", spike_rate=args.spike_rate)
        described = f"spike rate {args.spike_rate:g} per neuron and step"
    else:
        act = activity(artifact, "worst")
        described = "worst case (every input active, every neuron spiking)"
    dataflows = tuple(d.strip() for d in args.dataflow.split(",") if d.strip())
    result = search(artifact, config, args.latency_budget_ms, family, dev, act,
                    args.max_columns, dataflows, args.weights)
    chosen = result["chosen"]
    result.update({"budget_ms": args.latency_budget_ms, "clock_mhz": config.array.clock_mhz,
                   "family": family, "device": dev, "activity": described})
    if args.sim != "none":
        from sim.backends import run_rtl

        array = ArrayConfig(**chosen["array"])
        hw = HardwareParams.from_artifact(artifact, array)
        golden = GoldenModel(artifact)
        xq, _ = golden.quantize_input(synthetic_latents(
            args.confirm_vectors, artifact.config.network.timesteps, artifact.layers[0].n_in,
            args.seed))
        rtl = run_rtl(args.sim, artifact, xq, array,
                      keep_build=args.keep_build).counters["cycles"]
        model = expected_counters(hw, golden(xq))["cycles"]
        result["rtl_check"] = {"sim": args.sim, "vectors": len(xq),
                               "rtl_cycles": rtl.tolist(), "model_cycles": model.tolist(),
                               "cycles_equal": bool(np.array_equal(rtl, model))}
    def fill(root: Path) -> None:
        (root / "size.json").write_text(json.dumps(result, indent=2) + "\n")
        plot_pareto(result["points"], chosen, root / "pareto.png",
                    f"{args.config}: budget {args.latency_budget_ms:g} ms at "
                    f"{config.array.clock_mhz:g} MHz, {described}")

    atomic_directory(out, fill, owned=_is_size_output, force=args.force,
                     what="a size sweep (size.json)")
    if args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "points"}))
    else:
        print(f"chosen: {chosen['columns']} columns ({chosen['pes']} PEs, "
              f"{chosen['dataflow']}, weights {chosen['weights']}), "
              f"{chosen['latency_ms']:.4g} ms <= {args.latency_budget_ms:g} ms, "
              f"{chosen['lut']:.0f} LUTs, {chosen['energy_uj']:.4g} uJ ({family}); "
              f"sweep and figure in {out}")
        for caveat in chosen["model_caveats"]:
            print(f"resource model caveat: {caveat}")
    check = result.get("rtl_check")
    return 0 if check is None or check["cycles_equal"] else 1


def _is_size_output(path: Path) -> bool:
    return (path / "size.json").is_file()


def expect_active(ref) -> np.ndarray:
    return np.stack([r.active_inputs for r in ref.layers], axis=1)


ROOT = Path(__file__).resolve().parents[2]
#: The trajectories ``cosim`` reads without ``--dataset``: the project's own recorded sample.
DEFAULT_DATASET = DEFAULT_SAMPLE
#: The policy ``cosim`` runs without ``--policy`` (``make policy`` writes it).
DEFAULT_POLICY = ROOT / "policies" / "compact.pt"
DEFAULT_CONFIG = ROOT / "configs" / "compact.yaml"


def _episode_list(text: str | None, available: list[int], source: str) -> list[int]:
    if text is None:
        return list(available)
    try:
        episodes = [int(e) for e in text.split(",") if e.strip()]
    except ValueError:
        raise InputError(f"--episodes must be comma-separated integers, not {text!r}") from None
    bad = [e for e in episodes if e not in available]
    if not episodes or bad:
        raise InputError(f"--episodes: episode {bad[0] if bad else text!r} is not in "
                         f"{source} (it has episodes {available})")
    return episodes


def _shown(path) -> str:
    """``path`` relative to the working directory where under it (defaults are absolute)."""
    p = Path(path)
    try:
        return str(p.relative_to(Path.cwd())) if p.is_absolute() else str(p)
    except ValueError:
        return str(p)


def _cosim_commands(args: argparse.Namespace, episodes: list[int], artifact_dir: str,
                    backend: str) -> dict[str, str]:
    """The command lines that reproduce a cosim run's figures: the run itself with every
    default spelled out, ``estimate`` for its resources by synthesis and ``verify`` of its
    artifact."""
    import shlex

    run = ["spinal-hw", "cosim", "--dataset", _shown(args.dataset), "--episodes",
           ",".join(str(e) for e in episodes), "--policy", _shown(args.policy), "--config",
           _shown(args.config), "--backend", backend]
    if args.mapping:
        run += ["--mapping", _shown(args.mapping)]
    if args.artifact:
        run += ["--artifact", _shown(args.artifact)]
    if args.max_steps is not None:
        run += ["--max-steps", str(args.max_steps)]
    if args.raster_step:
        run += ["--raster-step", str(args.raster_step)]
    if args.synthesize:
        run.append("--synthesize")
    run += ["--out", _shown(args.out)]
    sim = backend if backend in RTL_BACKEND_NAMES else "verilator"
    return {"cosim": shlex.join(run),
            "estimate": shlex.join(["spinal-hw", "estimate", "--config", _shown(args.config),
                                    "--artifact", _shown(artifact_dir), "--no-fmax"]),
            "verify": shlex.join(["spinal-hw", "verify", "--artifact", _shown(artifact_dir),
                                  "--sim", sim, "--vectors", "100"])}


def _cmd_cosim(args: argparse.Namespace) -> int:
    from neurovla_host.cosim import cosimulate, plot_cosim, write_outputs
    from neurovla_host.mapping import PolicyDataset, check_dataset_dims
    from neurovla_host.policy import load_policy
    from neurovla_host.report import resource_lines, write_report
    from quantize.artifact import load_artifact
    from quantize.golden import GoldenModel

    config = load_config(args.config)
    dataset = PolicyDataset(args.dataset, args.mapping)
    check_dataset_dims(dataset, config, str(args.config))
    episodes = _episode_list(args.episodes, [e.index for e in dataset.dataset.episodes],
                             str(dataset.dataset.root))
    policy = load_policy(args.policy, config)
    artifact = load_artifact(args.artifact) if args.artifact else None
    out = Path(args.out)
    summary, rows, traces = cosimulate(
        policy, config, dataset, episodes, args.backend, out, artifact=artifact,
        max_steps=args.max_steps, progress=not args.json, policy_source=str(args.policy),
        force=args.force, synthesize=args.synthesize)
    summary["design"]["config"] = _shown(args.config)
    artifact_dir = str(args.artifact) if args.artifact else str(out / "artifact")
    summary["commands"] = _cosim_commands(args, episodes, artifact_dir, args.backend)
    if artifact is not None and artifact.config.array != config.array:
        summary["commands_note"] = (f"the artifact's array section differs from "
                                    f"{args.config}'s: `estimate` synthesises the config's")
    write_outputs(out, summary, rows, force=True)
    golden = GoldenModel(artifact or load_artifact(out / "artifact"))
    raster = None
    if rows:
        k = min(max(args.raster_step, 0), len(rows) - 1)
        raster = (traces["latents"][k], k)
    figures = plot_cosim(out, rows, traces, dataset.action_names, golden, raster)
    summary["figures"] = [str(f) for f in figures]
    summary["report"] = [str(out / "report.html"), str(out / "report.md")]
    write_outputs(out, summary, rows, force=True)
    write_report(out, summary)
    if args.json:
        print(json.dumps(summary))
    else:
        keys = ("backend", "episodes", "steps", "bit_exact_steps",
                "action_rmse_quant_vs_float", "action_max_abs_quant_vs_float", "cycles_mean",
                "cycles_max", "latency_ms_at_clock", "clock_mhz", "control_period_ms",
                "fits_control_period", "missing_channels", "reflex_latency_ms",
                "reflex_missed", "resources_source")
        for key in keys:
            if key in summary:
                print(f"{key:>30}: {summary[key]}")
        if "energy" in summary:
            e = summary["energy"]
            print(f"{'energy_uj_per_inference':>30}: {e['energy_uj']:.4g} ({e['family']}, "
                  f"{e['power_mw']:.0f} mW; coefficients {Path(e['coefficients']).name})")
        for label, text in resource_lines(summary):
            print(f"{label:>30}: {text}")
        print(f"{'outputs':>30}: {out}/steps.csv, summary.json, "
              f"{', '.join(f.name for f in figures)}, report.md")
        print(f"{'report':>30}: {out}/report.html")
    if "error" in summary:
        raise SpinalError(f"{summary['error']} (at control step {summary['died_at_step']}; "
                          f"the {len(rows)} steps done are in {out}/steps.csv)")
    return 0 if summary["bit_exact_steps"] == summary["steps"] else 1


def _cmd_record(args: argparse.Namespace) -> int:
    from neurovla_host.recorder import print_progress, record_dataset

    info = record_dataset(args.out, episodes=args.episodes, seed=args.seed,
                          max_steps=args.max_steps, image_size=args.image_size,
                          progress=print_progress, force=args.force)
    print(f"{args.out}: {info['total_episodes']} episodes, {info['total_frames']} rows at "
          f"{info['fps']} Hz, {sum(e['obstacle'] for e in info['episodes_meta'])} with the "
          f"obstacle, {sum(e['success'] for e in info['episodes_meta'])} placed")
    return 0


def _policy_dataset(args: argparse.Namespace, config):
    """The dataset of ``--dataset``/``--mapping``, its widths checked against ``config``."""
    from neurovla_host.mapping import PolicyDataset, check_dataset_dims

    dataset = PolicyDataset(args.dataset, args.mapping)
    check_dataset_dims(dataset, config, str(args.config))
    return dataset


def _cmd_train(args: argparse.Namespace) -> int:
    from neurovla_host.train import train, with_overrides

    config = with_overrides(load_config(args.config), args.steps, args.seed, args.qat)
    dataset = _policy_dataset(args, config)
    summary = train(config, dataset, args.out, resume=args.resume,
                    config_source=str(args.config), progress=not args.json,
                    force=args.force)
    if args.json:
        print(json.dumps(summary))
    else:
        held = summary["held_out"]
        print(f"{args.out}: step {summary['step']}, loss {summary['loss_first_50_mean']:.4f} "
              f"(first 50 steps) -> {summary['loss_last_50_mean']:.4f} (last 50)"
              + (f"; held-out episodes {held['episodes']}: chunk L1 {held['l1']:.4f}, "
                 f"first action {held['l1_first_action']:.4f} (mean-action predictor "
                 f"{held['l1_mean_action']:.4f})" if held else ""))
        print(f"policy: {Path(args.out) / 'policy.pt'} (resume from last.pt, curve in "
              f"metrics.json)")
    return 0


def _cmd_smoothness(args: argparse.Namespace) -> int:
    from neurovla_host.policy import load_policy
    from neurovla_host.smoothness import format_report, measure

    config = load_config(args.config)
    dataset = _policy_dataset(args, config)
    episodes = _episode_list(args.episodes, [e.index for e in dataset.dataset.episodes],
                             str(dataset.dataset.root))
    channels = [c.strip() for c in args.channels.split(",")] if args.channels else None
    policy = load_policy(args.policy, config)
    report = measure(policy, dataset, episodes, config, channels)
    report.update({"policy": str(args.policy), "dataset": str(args.dataset)})
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def _cmd_policy_latents(args: argparse.Namespace) -> int:
    from neurovla_host.cosim import calibrate
    from neurovla_host.policy import load_policy
    from neurovla_host.replay import load_episodes

    config = load_config(args.config)
    dataset = _policy_dataset(args, config)
    episodes = _episode_list(args.episodes, [e.index for e in dataset.dataset.episodes],
                             str(dataset.dataset.root))
    policy = load_policy(args.policy, config)
    x = calibrate(policy, config, dataset, load_episodes(dataset, episodes, policy, config,
                                                         None))
    _save_npy(args.output, x, args.force)
    print(json.dumps({"latents": args.output, "shape": list(x.shape), "episodes": episodes}))
    return 0


#: Arrays ``compare`` checks for equality, in order.
COMPARED = ("actions_int", "spike_counts")


def _load_result(path: str) -> dict[str, np.ndarray]:
    """A run result (``spinal-hw run -o X.npz``), its arrays' types and shapes checked."""
    import zipfile

    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise InputError(f"{path}: a plain array, not an .npz run result of "
                             "`spinal-hw run`")
        with data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise InputError(f"{path}: no such result file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: a directory, not an .npz result file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise InputError(f"{path}: not a readable .npz result ({one_line(err)})") from None
    for key in (*COMPARED, "actions"):
        if key not in arrays:
            raise InputError(f"{path}: missing array '{key}' (not a spinal-hw run result)")
    for key in COMPARED:
        if not np.issubdtype(arrays[key].dtype, np.integer):
            raise InputError(f"{path}: array '{key}' must hold integers, not "
                             f"{arrays[key].dtype}")
    if not np.issubdtype(arrays["actions"].dtype, np.floating):
        raise InputError(f"{path}: array 'actions' must be floating point, not "
                         f"{arrays['actions'].dtype}")
    if arrays["actions_int"].size == 0:
        raise InputError(f"{path}: array 'actions_int' is empty (no inference to compare)")
    if not np.isfinite(arrays["actions"]).all():
        raise InputError(f"{path}: array 'actions' holds NaN or Inf values")
    return arrays


def compare_results(a: dict[str, np.ndarray], b: dict[str, np.ndarray], name_a: str,
                    name_b: str) -> dict:
    """Element-wise comparison of two run results (``actions_int`` and ``spike_counts``)."""
    out: dict = {"a": name_a, "b": name_b}
    mismatches = 0
    for key in (*COMPARED, "actions"):
        if a[key].shape != b[key].shape:
            raise InputError(f"{name_b}: array '{key}' has shape {list(b[key].shape)}, but "
                             f"{name_a} has {list(a[key].shape)}")
    for key in COMPARED:
        diff = int(np.count_nonzero(a[key] != b[key]))
        out[f"{key}_mismatches"] = diff
        mismatches += diff
    first = np.argwhere(a["actions_int"] != b["actions_int"])
    err = a["actions"].astype(np.float64) - b["actions"].astype(np.float64)
    out.update({
        "bit_exact": mismatches == 0,
        "mismatches": mismatches,
        "elements": int(sum(a[k].size for k in COMPARED)),
        "first_mismatch": first[0].tolist() if len(first) else None,
        "actions_rmse": float(np.sqrt(np.mean(err ** 2))),
        "actions_max_abs": float(np.abs(err).max()),
    })
    return out


def _cmd_compare(args: argparse.Namespace) -> int:
    result = compare_results(_load_result(args.a), _load_result(args.b), args.a, args.b)
    if args.json:
        print(json.dumps(result))
    else:
        verdict = "bit-exact" if result["bit_exact"] else f"{result['mismatches']} mismatches"
        print(f"{args.a} vs {args.b}: {verdict} over {result['elements']} elements; "
              f"action rmse {result['actions_rmse']:.6g}, max abs "
              f"{result['actions_max_abs']:.6g}")
    return 0 if result["bit_exact"] else 1


def _policy_replay_args(p: argparse.ArgumentParser) -> None:
    """The options of every command that replays recorded episodes through a policy."""
    p.add_argument("--policy", default=str(DEFAULT_POLICY),
                   help="policy checkpoint (default: policies/compact.pt)")
    p.add_argument("--dataset", default=str(DEFAULT_DATASET),
                   help="LeRobot v2.1 dataset (default: the shipped sample, data/sample)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG),
                   help="YAML config (default: configs/compact.yaml)")
    p.add_argument("--episodes", default=None, help="comma-separated episodes (default: all)")
    p.add_argument("--mapping", default=None,
                   help="dataset mapping YAML (default: picked from meta/info.json)")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (argparse prints the usage first)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} "
                                  f"(see {self.prog} --help)\n")


def _number(kind: type, low: float, high: float | None = None, what: str = ""):
    """An argparse ``type`` that accepts ``kind`` values in ``[low, high]``."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what or kind.__name__}, "
                                             f"not {text!r}") from None
        if value != value or value < low or (high is not None and value > high):
            show = (lambda v: f"{v:g}") if kind is float else str
            bound = f"in [{show(low)}, {show(high)}]" if high is not None else f">= {show(low)}"
            raise argparse.ArgumentTypeError(f"must be {bound}, not {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


#: Option types: counts of at least one, counts from zero, seeds, probabilities. Options
#: whose library function checks them itself (a latency budget, a clock) are left to it.
COUNT = _number(int, 1, what="a whole number")
INDEX = _number(int, 0, what="a whole number")
SEED = _number(int, 0, 2 ** 32 - 1, what="a whole number")
PROBABILITY = _number(float, 0.0, 1.0, what="a number")


def _force_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true",
                   help="replace an existing output that this command did not write (a file "
                        "is never replaced by a directory, nor a directory by a file)")


def _synthesize_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--synthesize", action="store_true",
                   help="the design's LUT/FF/BRAM/DSP per family from Yosys, as `spinal-hw "
                        "estimate` synthesises them (cached in build/estimate; minutes when "
                        "cold), instead of the analytic model")


def _keep_build_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--keep-build", action="store_true",
                   help="keep the simulator's scratch directory (kept anyway, and named, "
                        "when the simulation fails)")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = _Parser(
        prog="spinal-hw",
        description="Co-design toolkit for the NeuroVLA spinal SNN processor: quantise a "
                    "trained spinal network to fixed point, generate its accelerator's "
                    "Verilog, verify float, golden model and RTL against each other, estimate "
                    "resources and energy, size the array, and co-simulate the whole policy "
                    "on recorded episodes. Exit status: 0 agreed, 1 not bit-exact, 2 bad "
                    "input, 3 an internal error.")
    parser.add_argument("--version", action="version", version=f"spinal-hw {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help=f"show the traceback of an internal error (or set {DEBUG_ENV}=1)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("init", help="write a freshly initialised spinal checkpoint",
                       description="Build a spinal SNN of the config's topology with the "
                                   "upstream initialisation and save its state_dict (upstream "
                                   "key layout). --teacher-steps fits it to the synthetic "
                                   "teacher task first (trained-like weights).")
    p.add_argument("--config", required=True, help="YAML config with a complete network")
    p.add_argument("-o", "--output", required=True, help="checkpoint file to write (.pt)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--teacher-steps", type=INDEX, default=0,
                   help="Adam steps on the synthetic teacher task (default 0: untrained)")
    p.add_argument("--policy", action="store_true",
                   help="write a whole policy (cortex, Q-Former, cerebellum, spinal SNN; "
                        "sizes from the config's 'policy' section), not the spinal SNN alone")
    _force_arg(p)
    p.set_defaults(func=_cmd_init)

    p = sub.add_parser("latents", help="write synthetic latent sequences [N, T, d_in]",
                       description="Draw N synthetic latent token sequences (float32 .npy).")
    p.add_argument("--config", required=True)
    p.add_argument("-n", type=COUNT, default=64, help="number of sequences")
    p.add_argument("--steps", type=COUNT, default=None, help="T (default network.timesteps)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("-o", "--output", required=True)
    _force_arg(p)
    p.set_defaults(func=_cmd_latents)

    p = sub.add_parser("quantize", help="quantise a checkpoint into an artifact directory",
                       description="Quantise a spinal state_dict with the config's fixed-point "
                                   "formats and write a versioned artifact (manifest, integer "
                                   "arrays, $readmemh files, report).")
    p.add_argument("checkpoint", help="torch state_dict file (upstream layout, prefix optional)")
    p.add_argument("--config", default=None, help="YAML config (default: built-in formats)")
    p.add_argument("-o", "--output", required=True, help="artifact directory to write")
    p.add_argument("--calib", default=None, help="calibration latents .npy [N, T, d_in]")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    _force_arg(p)
    p.set_defaults(func=_cmd_quantize)

    p = sub.add_parser("run", help="run latents through a backend",
                       description="Run float latents [N, T, d_in] through one backend and "
                                   "write actions, actions_int, spike_counts and event "
                                   "counters to an .npz.")
    p.add_argument("--artifact", required=True)
    p.add_argument("--backend", required=True,
                   choices=list(BACKEND_NAMES))
    p.add_argument("--latents", required=True, help="float latents .npy [N, T, d_in]")
    p.add_argument("-o", "--output", required=True, help="result .npz to write")
    p.add_argument("--config", default=None,
                   help="YAML whose 'array' section overrides the artifact's (RTL backends)")
    _force_arg(p)
    _keep_build_arg(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("generate", help="write the accelerator's Verilog for an artifact",
                       description="Generate spinal_accel.v, its memory images (mem/*.hex) and "
                                   "spinal_accel.json (ports, parameters, memory map).")
    p.add_argument("--artifact", required=True)
    p.add_argument("--config", default=None,
                   help="YAML whose 'array' section overrides the artifact's")
    p.add_argument("-o", "--output", required=True, help="output directory")
    _force_arg(p)
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser("verify", help="RTL vs golden model on random vectors",
                       description="Simulate the artifact's RTL on random latent vectors and "
                                   "compare every action, every per-layer spike count and the "
                                   "cycle count with the golden model and the cycle model. "
                                   "Exit status 0 when all agree, 1 when not, 2 on bad input.")
    p.add_argument("--artifact", required=True)
    p.add_argument("--sim", required=True, choices=list(RTL_BACKEND_NAMES))
    p.add_argument("--vectors", type=COUNT, default=100)
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--config", default=None,
                   help="YAML whose 'array' section overrides the artifact's")
    p.add_argument("--waves", default=None,
                   help="dump a waveform (.vcd; .fst on icarus) of vector --vector only")
    p.add_argument("--vector", type=INDEX, default=0, help="the vector --waves records")
    p.add_argument("--family", default="xilinx7",
                   help="device family of the energy figures (configs/energy/<family>.yaml)")
    _synthesize_arg(p)
    p.add_argument("--json", action="store_true")
    _keep_build_arg(p)
    p.set_defaults(func=_cmd_verify)

    p = sub.add_parser("estimate", help="LUT/FF/BRAM/DSP by synthesis, Fmax, energy",
                       description="Synthesise the design's Verilog with the pinned Yosys for "
                                   "each family (per block and in total), place and route it "
                                   "on an ECP5 device with nextpnr for an Fmax, and give the "
                                   "analytic model's figures and the energy per inference of "
                                   "the golden-model activity. Results are cached by content "
                                   "hash under --cache.")
    p.add_argument("--config", required=True,
                   help="YAML config: the network (without --artifact) and the array")
    p.add_argument("--artifact", default=None,
                   help="quantised artifact (default: an untrained seed-0 network of the "
                        "config, as `make rtl` builds)")
    p.add_argument("--families", default="xilinx7,ecp5,ice40",
                   help="comma-separated families (xilinx7, ecp5, ice40)")
    p.add_argument("--device", default="LFE5U-85F",
                   help="ECP5 device for nextpnr's Fmax (configs/devices.yaml)")
    p.add_argument("--no-fmax", action="store_true", help="skip place and route")
    p.add_argument("--columns", type=COUNT, default=None,
                   help="array columns (default: the config's array.columns)")
    p.add_argument("--dataflow", default=None, choices=DATAFLOWS,
                   help="array dataflow (default: the config's array.dataflow)")
    p.add_argument("--cache", default=str(ROOT / "build" / "estimate"),
                   help="cache directory (default build/estimate)")
    p.add_argument("--vectors", type=COUNT, default=64,
                   help="synthetic latent sequences for the energy figures")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_estimate)

    p = sub.add_parser("size", help="the smallest array that meets a latency budget",
                       description="Search the array shapes for the one with the fewest "
                                   "estimated LUTs (analytic model) that meets the latency "
                                   "budget at the given activity (worst case by default) and "
                                   "fits the device; write size.json and pareto.png (latency "
                                   "vs LUTs, colour = energy) to --out and confirm the chosen "
                                   "point's cycles in an RTL simulation. Exit status 2 naming "
                                   "the binding constraint when nothing meets the budget.")
    p.add_argument("--config", required=True)
    p.add_argument("--artifact", default=None,
                   help="quantised artifact (default: an untrained seed-0 network of --config)")
    p.add_argument("--latency-budget-ms", type=float, required=True)
    p.add_argument("--clock-mhz", type=float, default=None,
                   help="clock (default: the config's array.clock_mhz)")
    p.add_argument("--device", default=None, help="device of configs/devices.yaml")
    p.add_argument("--family", default="xilinx7",
                   help="family of the resource and energy models without --device")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--activity", default=None,
                       help="latents .npy [N, T, d_in]: size for the golden model's activity")
    group.add_argument("--spike-rate", type=PROBABILITY, default=None,
                       help="independent spike probability per neuron and step")
    p.add_argument("--max-columns", type=COUNT, default=None)
    p.add_argument("--dataflow", default=",".join(DATAFLOWS),
                   help="dataflows to search, comma-separated (default: all)")
    p.add_argument("--weights", default="auto", choices=WEIGHT_PLACEMENTS,
                   help="weights on chip, through the external port, or on chip unless "
                        "they exceed the device's block RAM (auto)")
    p.add_argument("--sim", default="verilator", choices=[*RTL_BACKEND_NAMES, "none"],
                   help="simulator that confirms the chosen point's cycles")
    p.add_argument("--confirm-vectors", type=COUNT, default=4)
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--json", action="store_true")
    _force_arg(p)
    _keep_build_arg(p)
    p.set_defaults(func=_cmd_size)

    p = sub.add_parser("cosim", help="co-simulate the whole policy on recorded trajectories",
                       description="Run the policy (cortex and cerebellum in torch) on recorded "
                                   "episodes, streaming each step's latents to the simulated "
                                   "accelerator; check every inference against the golden "
                                   "model, compare actions with the float policy, and write "
                                   "steps.csv, summary.json (cycles, latency, resources and "
                                   "energy per family), figures and report.html / report.md "
                                   "to --out. Exit status "
                                   "0 when every step is bit-exact, 1 when not, 2 on bad "
                                   "input or a simulator that died (the steps done are kept).")
    _policy_replay_args(p)
    p.add_argument("--artifact", default=None,
                   help="quantised artifact to use (default: quantise the policy's spinal SNN, "
                        "calibrated on its own latents on these episodes)")
    p.add_argument("--backend", default="verilator",
                   choices=list(BACKEND_NAMES))
    p.add_argument("--max-steps", type=COUNT, default=None, help="steps per episode at most")
    p.add_argument("--raster-step", type=INDEX, default=0,
                   help="the step (row of steps.csv) whose spike raster is drawn")
    p.add_argument("--out", required=True, help="output directory")
    _synthesize_arg(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    _force_arg(p)
    p.set_defaults(func=_cmd_cosim)

    p = sub.add_parser("record", help="record simulated pick-and-place episodes (LeRobot v2.1)",
                       description="Simulate the 7-DoF arm (MuJoCo) with its scripted expert and "
                                   "write a LeRobot v2.1 dataset: 200 Hz rows with joints, "
                                   "end-effector pose, gripper, wrist wrench and the 7-d delta "
                                   "action; a 20 Hz camera held between renders; odd episodes "
                                   "meet an obstacle. The same seed gives the same values.")
    p.add_argument("--out", required=True, help="dataset directory (replaced atomically)")
    p.add_argument("--episodes", type=int, default=8, help="episode count (default 8)")
    p.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="rows per episode at most (default: until the expert is done)")
    p.add_argument("--image-size", type=int, default=96,
                   help="camera image side, pixels (even, 16 to 256)")
    _force_arg(p)
    p.set_defaults(func=_cmd_record)

    p = sub.add_parser("train", help="behaviour-clone the policy on recorded episodes",
                       description="Train the Q-Former, cerebellum and spinal SNN end to end "
                                   "(surrogate gradients, L1 on both refinement passes' action "
                                   "chunks) on a LeRobot v2.1 dataset, the cortex backbone "
                                   "frozen; the config's 'train' section holds the "
                                   "hyper-parameters. Writes OUT/last.pt (resumable), "
                                   "OUT/policy.pt and OUT/metrics.json atomically at every "
                                   "checkpoint; the last train.holdout_episodes episodes are "
                                   "held out for the offline action error.")
    p.add_argument("--dataset", required=True, help="LeRobot v2.1 dataset directory")
    p.add_argument("--config", required=True, help="YAML config (network, policy, train)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--steps", type=COUNT, default=None, help="optimiser steps (train.steps)")
    p.add_argument("--seed", type=SEED, default=None,
                   help="seed of the batch order and the initialisation (train.seed and "
                        "policy.seed)")
    p.add_argument("--qat", action="store_true",
                   help="quantisation-aware training of the spinal SNN (fake-quantised "
                        "inputs and weights, numerics section)")
    p.add_argument("--resume", action="store_true",
                   help="continue OUT/last.pt: optimiser state, step, loss curve")
    p.add_argument("--mapping", default=None,
                   help="dataset mapping YAML (default: picked from meta/info.json)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON, no bar")
    _force_arg(p)
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("smoothness", help="commanded jerk with and without the cerebellum",
                       description="Replay recorded episodes open loop through the policy and "
                                   "report the mean absolute commanded acceleration and jerk "
                                   "of its continuous action channels with the cerebellum and "
                                   "without it (tokens straight to the spinal SNN, one pass), "
                                   "beside the recorded expert's.")
    _policy_replay_args(p)
    p.add_argument("--channels", default=None,
                   help="comma-separated action channels (default: the q99-normalised ones)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_smoothness)

    p = sub.add_parser("policy-latents", help="a policy's own latents on recorded episodes",
                       description="Run the float policy on recorded episodes and write the "
                                   "spinal SNN's input latents [N, T, d_in] of both refinement "
                                   "passes on evenly spread steps (numerics.calib_sequences in "
                                   "all), the calibration `spinal-hw cosim` uses; for "
                                   "`spinal-hw quantize --calib`.")
    _policy_replay_args(p)
    p.add_argument("-o", "--output", required=True, help="latents .npy to write")
    _force_arg(p)
    p.set_defaults(func=_cmd_policy_latents)

    p = sub.add_parser("compare", help="compare two run results",
                       description="Compare actions_int and spike_counts of two run results "
                                   "element by element. Exit status 0 when bit-exact, 1 when "
                                   "not, 2 on bad input.")
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_compare)
    return parser


#: Exit statuses: 0 agreed, 1 ran but disagreed (not bit-exact), 2 bad input, 3 a bug.
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
#: Set to any non-empty value for the traceback of an internal error (as ``--debug``).
DEBUG_ENV = "SPINAL_HW_DEBUG"


def _os_error_line(err: OSError) -> str:
    """``PATH: reason`` for an operating-system error (unwritable path, full disk, ...)."""
    reason = err.strerror or type(err).__name__
    names = [n for n in (err.filename, err.filename2) if n is not None]
    return f"{': '.join(str(n) for n in names)}: {reason}" if names else one_line(err)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    # Python's default format takes two lines (the location, then the source line); a
    # warning a user is meant to read is one line naming the command.
    print(f"spinal-hw: warning: {one_line(message)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run one command; see the module docstring for the exit statuses."""
    import os
    import warnings

    args = build_parser().parse_args(argv)
    debug = args.debug or bool(os.environ.get(DEBUG_ENV))
    prefix = f"spinal-hw {args.command}"
    with warnings.catch_warnings():
        if not debug:
            warnings.showwarning = _show_warning
        try:
            return args.func(args)
        except SpinalError as err:
            print(f"{prefix}: error: {one_line(err)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except OSError as err:
            # An output the operating system refuses (read-only file system, /proc, a full
            # disk) or an input it cannot read: the user's path, not a bug of the tool.
            print(f"{prefix}: error: {_os_error_line(err)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except UnicodeDecodeError as err:
            print(f"{prefix}: error: an input file is not UTF-8 text ({one_line(err)})",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print(f"{prefix}: interrupted", file=sys.stderr)
            return 130
        except Exception as err:
            if debug:
                raise
            print(f"{prefix}: internal error: {type(err).__name__}: {one_line(str(err))} "
                  f"(a bug in spinal-hw; --debug or {DEBUG_ENV}=1 shows the traceback)",
                  file=sys.stderr)
            return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
