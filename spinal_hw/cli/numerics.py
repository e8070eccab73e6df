"""Commands of the numerical flow: a checkpoint, latents, its artifact, runs, comparisons.

``init``, ``latents``, ``quantize``, ``run`` (any backend of the one registry) and
``compare`` (two run results, :func:`sim.verify.compare_results`).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from ..config import load_config
from ..errors import InputError, SpinalError
from .options import (
    ALWAYS_JSON,
    BACKEND_NAMES,
    COUNT,
    INDEX,
    INPUT_FILE,
    PATH,
    RTL_BACKEND_NAMES,
    SEED,
    SEQUENCES,
    Command,
    array_override,
    config_file,
    force_arg,
    is_run_result,
    json_arg,
    keep_build_arg,
    output_arg,
    save_npy,
)

__all__ = ["COMMANDS", "Compare", "Init", "Latents", "Quantize", "Run"]


class Init(Command):
    """``spinal-hw init``: write a freshly initialised spinal checkpoint."""

    name = "init"
    help = "write a freshly initialised spinal checkpoint"
    description = ("Build a spinal SNN of the config's topology with the upstream initialisation "
                   "and save its state_dict (upstream key layout). --teacher-steps fits it to the "
                   "synthetic teacher task first (trained-like weights).")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--config", required=True, help="YAML config with a complete network")
        output_arg(p, "checkpoint file to write (.pt)")
        json_arg(p, ALWAYS_JSON)
        p.add_argument("--seed", type=SEED, default=0)
        p.add_argument("--teacher-steps", type=INDEX, default=0,
                       help="Adam steps on the synthetic teacher task (default 0: untrained)")
        p.add_argument("--policy", action="store_true",
                       help="write a whole policy (cortex, Q-Former, cerebellum, spinal SNN; "
                            "sizes from the config's 'policy' section), not the spinal SNN alone")
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        import dataclasses

        import torch

        from neurovla_host.policy import build_policy
        from quantize.spinal import build_model
        from quantize.teacher import fit_teacher

        from ..fsutil import atomic_save, check_output_file, unprovable

        config = load_config(args.config)
        if not config.network.complete:
            raise SpinalError(f"{args.config}: section 'network' must give d_in, hidden, blocks, "
                              "integrator and d_out to build a model")
        inputs = [config_file(args.config)]
        out = check_output_file(args.output, owned=unprovable, force=args.force,
                                what="a torch checkpoint", inputs=inputs)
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
        atomic_save(out, lambda f: torch.save(state, f), owned=unprovable,
                    force=args.force, what="a torch checkpoint", inputs=inputs)
        summary = {"checkpoint": args.output, "policy": args.policy, "seed": args.seed,
                   "teacher_steps": args.teacher_steps,
                   "loss_first": losses[0] if losses else None,
                   "loss_last": losses[-1] if losses else None}
        print(json.dumps(summary))
        return 0


class Latents(Command):
    """``spinal-hw latents``: write synthetic latent sequences [N, T, d_in]."""

    name = "latents"
    help = "write synthetic latent sequences [N, T, d_in]"
    description = "Draw N synthetic latent token sequences (float32 .npy)."

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--config", required=True)
        p.add_argument("-n", type=SEQUENCES, default=64, help="number of sequences")
        p.add_argument("--steps", type=COUNT, default=None, help="T (default network.timesteps)")
        p.add_argument("--seed", type=SEED, default=0)
        output_arg(p, "latents .npy to write")
        json_arg(p, ALWAYS_JSON)
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from quantize.latents import synthetic_latents

        from ..fsutil import check_output_file, unprovable

        config = load_config(args.config)
        if config.network.d_in is None:
            raise SpinalError(f"{args.config}: field 'network.d_in' is needed to draw latents")
        # Before drawing (-n 10**8 takes minutes): the output save_npy would refuse.
        check_output_file(args.output, owned=unprovable, force=args.force,
                          what="an .npy array", inputs=[config_file(args.config)])
        steps = args.steps or config.network.timesteps
        x = synthetic_latents(args.n, steps, config.network.d_in, args.seed)
        save_npy(args.output, x, args.force, inputs=[config_file(args.config)])
        print(json.dumps({"latents": args.output, "shape": list(x.shape)}))
        return 0


class Quantize(Command):
    """``spinal-hw quantize``: quantise a checkpoint into an artifact directory."""

    name = "quantize"
    help = "quantise a checkpoint into an artifact directory"
    description = ("Quantise a spinal state_dict with the config's fixed-point formats and write a "
                   "versioned artifact (manifest, integer arrays, $readmemh files, report).")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("checkpoint", type=INPUT_FILE,
                       help="torch state_dict file (upstream layout, prefix optional)")
        p.add_argument("--config", default=None, help="YAML config (default: built-in formats)")
        output_arg(p, "artifact directory to write")
        p.add_argument("--calib", default=None, type=INPUT_FILE,
                       help="calibration latents .npy [N, T, d_in]")
        json_arg(p, "print the report as JSON")
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from quantize.flow import quantize_checkpoint
        from quantize.report import format_report

        config = load_config(args.config)
        artifact, report = quantize_checkpoint(args.checkpoint, config, args.output, args.calib,
                                               force=args.force,
                                               inputs=[config_file(args.config)])
        if args.json:
            print(json.dumps(report, indent=2))
        else:
            print(format_report(report))
            print(f"artifact written to {artifact.path} (report.json, report.png)")
        return 0


class Run(Command):
    """``spinal-hw run``: run latents through a backend."""

    name = "run"
    help = "run latents through a backend"
    description = ("Run float latents [N, T, d_in] through one backend and write actions, "
                   "actions_int, spike_counts and event counters to an .npz.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--artifact", required=True, type=PATH)
        p.add_argument("--backend", required=True, choices=list(BACKEND_NAMES))
        p.add_argument("--latents", required=True, type=INPUT_FILE,
                       help="float latents .npy [N, T, d_in]")
        output_arg(p, "result .npz to write")
        json_arg(p, ALWAYS_JSON)
        p.add_argument("--config", default=None,
                       help="YAML whose 'array' section overrides the artifact's (RTL backends)")
        force_arg(p)
        keep_build_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from quantize.artifact import check_outside, load_artifact
        from quantize.backends import run_backend
        from quantize.quantizer import load_latents

        from ..fsutil import atomic_save, check_output_file

        if args.config and args.backend not in RTL_BACKEND_NAMES:
            # Its array section is all run reads from it, and only a simulated design has
            # one: the result would be the same without it, which said nothing. (--config ''
            # is refused as such by array_override.)
            raise InputError(f"--config: --backend {args.backend} has no array to override "
                             f"(only {', '.join(RTL_BACKEND_NAMES)} read one; give no "
                             "--config)")
        artifact = load_artifact(args.artifact)
        inputs = [args.artifact, args.latents, config_file(args.config)]
        check_output_file(args.output, owned=is_run_result, force=args.force,
                          what="a run result (.npz)", inputs=inputs)
        check_outside(args.output, args.artifact)
        latents = load_latents(args.latents, artifact.layers[0].n_in,
                               artifact.config.network.timesteps)
        run = run_backend(args.backend, artifact, latents, array=array_override(args, artifact),
                          keep_build=args.keep_build)
        result = {**run.arrays(), "backend": np.array(args.backend)}
        atomic_save(args.output, lambda f: np.savez(f, **result), owned=is_run_result,
                    force=args.force, what="a run result (.npz)", inputs=inputs)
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


class Compare(Command):
    """``spinal-hw compare``: compare two run results."""

    name = "compare"
    help = "compare two run results"
    description = ("Compare actions_int and spike_counts of two run results element by element. "
                   "Exit status 0 when bit-exact, 1 when not, 2 on bad input.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("a", type=INPUT_FILE)
        p.add_argument("b", type=INPUT_FILE)
        json_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from sim.verify import compare_results, load_result

        result = compare_results(load_result(args.a), load_result(args.b), args.a, args.b)
        if args.json:
            print(json.dumps(result))
        else:
            verdict = "bit-exact" if result["bit_exact"] else f"{result['mismatches']} mismatches"
            print(f"{args.a} vs {args.b}: {verdict} over {result['elements']} elements; "
                  f"action rmse {result['actions_rmse']:.6g}, max abs "
                  f"{result['actions_max_abs']:.6g}")
        return 0 if result["bit_exact"] else 1


#: In the order of ``spinal-hw --help``.
COMMANDS = (Init, Latents, Quantize, Run, Compare)
