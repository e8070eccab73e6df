"""Commands of the whole policy: co-simulation, recording, training, smoothness, latents.

``cosim``, ``record``, ``train``, ``smoothness`` and ``policy-latents``: each replays or
records episodes through the host modules (:mod:`neurovla_host`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..config import load_config, read_config
from ..errors import SpinalError
from .explore import scheduler_arg
from .options import (
    ALWAYS_JSON,
    BACKEND_NAMES,
    COUNT,
    INDEX,
    PATH,
    RTL_BACKEND_NAMES,
    SEED,
    WHOLE,
    Command,
    check_beside_artifact,
    config_file,
    episode_list,
    force_arg,
    json_arg,
    output_arg,
    policy_dataset,
    policy_replay_args,
    save_npy,
    shown,
    synthesize_arg,
)

__all__ = ["COMMANDS", "Cosim", "PolicyLatents", "Record", "Smoothness", "Train"]


def cosim_commands(args: argparse.Namespace, episodes: list[int], artifact_dir: str,
                    backend: str) -> dict[str, str]:
    """The command lines that reproduce a cosim run's figures: the run itself with every
    default spelled out, ``estimate`` for its resources by synthesis and ``verify`` of its
    artifact."""
    import shlex

    run = ["spinal-hw", "cosim", "--dataset", shown(args.dataset), "--episodes",
           ",".join(str(e) for e in episodes), "--policy", shown(args.policy), "--config",
           shown(args.config), "--backend", backend]
    if args.mapping:
        run += ["--mapping", shown(args.mapping)]
    if args.artifact:
        run += ["--artifact", shown(args.artifact)]
    if args.max_steps is not None:
        run += ["--max-steps", str(args.max_steps)]
    if args.raster_step:
        run += ["--raster-step", str(args.raster_step)]
    if args.synthesize:
        run.append("--synthesize")
    run += ["--output", shown(args.output)]
    sim = backend if backend in RTL_BACKEND_NAMES else "verilator"
    return {"cosim": shlex.join(run),
            "estimate": shlex.join(["spinal-hw", "estimate", "--config", shown(args.config),
                                    "--artifact", shown(artifact_dir), "--no-fmax"]),
            "verify": shlex.join(["spinal-hw", "verify", "--artifact", shown(artifact_dir),
                                  "--sim", sim, "--vectors", "100"])}


class Cosim(Command):
    """``spinal-hw cosim``: co-simulate the whole policy on recorded trajectories."""

    name = "cosim"
    help = "co-simulate the whole policy on recorded trajectories"
    description = ("Run the policy (cortex and cerebellum in torch) on recorded episodes, "
                   "streaming each step's latents to the simulated accelerator; check every "
                   "inference against the golden model, compare actions with the float policy, and "
                   "write steps.csv, summary.json (cycles, latency, resources and energy per "
                   "family), figures and report.html / report.md to --output. Exit status 0 when "
                   "every step is bit-exact, 1 when not, 2 on bad input or a simulator that died "
                   "(the steps done are kept).")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        policy_replay_args(p)
        p.add_argument("--artifact", default=None, type=PATH,
                       help="quantised artifact to use (default: quantise the policy's spinal SNN, "
                            "calibrated on its own latents on these episodes); its numerics are "
                            "run, and a --config numerics field other than its own is refused")
        p.add_argument("--backend", default="verilator",
                       choices=list(BACKEND_NAMES),
                       help="the accelerator under test (default verilator: the bare core; "
                            "verilator-axi: the AXI shell, every inference through the host "
                            "driver, the counters read over AXI4-Lite)")
        p.add_argument("--max-steps", type=COUNT, default=None, help="steps per episode at most")
        p.add_argument("--raster-step", type=INDEX, default=None,
                       help="the step (row of steps.csv, from 0) whose spike raster is drawn "
                            "(default 0; a step past those co-simulated is refused before "
                            "the run)")
        output_arg(p, "output directory")
        synthesize_arg(p)
        scheduler_arg(p, "episodes", default="local")
        json_arg(p, "print the summary as JSON")
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from neurovla_host.cosim import cosimulate, plot_cosim, write_outputs
        from neurovla_host.mapping import PolicyDataset, check_dataset_dims
        from neurovla_host.policy import load_policy
        from neurovla_host.report import resource_lines, write_report
        from quantize.artifact import load_artifact
        from quantize.golden import GoldenModel

        config, given = read_config(args.config)
        dataset = PolicyDataset(args.dataset, args.mapping)
        check_dataset_dims(dataset, config, str(args.config))
        episodes = episode_list(args.episodes, [e.index for e in dataset.dataset.episodes],
                                 str(dataset.dataset.root))
        policy = load_policy(args.policy, config)
        artifact = load_artifact(args.artifact) if args.artifact else None
        if artifact is not None:
            # The artifact's numerics are the ones run, and the summary would name the
            # config's as the design's. Its network is check_artifact's (cosimulate), against
            # the policy's spinal SNN, which loaded under this config's network.
            check_beside_artifact(args.config, given, config, artifact, array=False,
                                  sections=("numerics",),
                                  role="cosim runs the artifact's numerics: give the config "
                                       "it was quantised with")
        out = Path(args.output)
        summary, rows, traces = cosimulate(
            policy, config, dataset, episodes, args.backend, out, artifact=artifact,
            max_steps=args.max_steps, progress=not args.json, policy_source=str(args.policy),
            force=args.force, synthesize=args.synthesize, scheduler=args.scheduler,
            raster_step=args.raster_step,
            inputs=[args.policy, config_file(args.config), args.mapping])
        summary["design"]["config"] = shown(args.config)
        artifact_dir = str(args.artifact) if args.artifact else str(out / "artifact")
        summary["commands"] = cosim_commands(args, episodes, artifact_dir, args.backend)
        if artifact is not None and artifact.config.array != config.array:
            summary["commands_note"] = (f"the artifact's array section differs from "
                                        f"{args.config}'s: `estimate` synthesises the config's")
        write_outputs(out, summary, rows, force=True)
        golden = GoldenModel(artifact or load_artifact(out / "artifact"))
        # cosimulate refused a step past the run's; a simulator that died before it leaves
        # no raster rather than another step's.
        k = args.raster_step or 0
        raster = (traces["latents"][k], k) if k < len(rows) else None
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
                    "reflex_missed", "input_clipped", "resources_source")
            for key in keys:
                if key in summary:
                    print(f"{key:>30}: {summary[key]}")
            if "saturations" in summary:
                sat = summary["saturations"]
                print(f"{'saturations':>30}: {sat['total']} (current {sat['current']}, "
                      f"membrane {sat['membrane']}, output {sat['output']})")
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


class Record(Command):
    """``spinal-hw record``: record simulated pick-and-place episodes (LeRobot v2.1)."""

    name = "record"
    help = "record simulated pick-and-place episodes (LeRobot v2.1)"
    description = ("Simulate the 7-DoF arm (MuJoCo) with its scripted expert and write a LeRobot "
                   "v2.1 dataset: 200 Hz rows with joints, end-effector pose, gripper, wrist "
                   "wrench and the 7-d delta action; a 20 Hz camera held between renders; odd "
                   "episodes meet an obstacle. The same seed gives the same values.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        output_arg(p, "dataset directory (replaced atomically)")
        json_arg(p, "print the summary as JSON")
        # Their ranges are record_dataset's to check (and name); the seed is every
        # command's.
        p.add_argument("--episodes", type=WHOLE, default=8, help="episode count (default 8)")
        p.add_argument("--seed", type=SEED, default=0, help="layout seed (default 0)")
        p.add_argument("--max-steps", type=WHOLE, default=None,
                       help="rows per episode at most (default: until the expert is done)")
        p.add_argument("--image-size", type=WHOLE, default=96,
                       help="camera image side, pixels (even, 16 to 256)")
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from neurovla_host.recorder import print_progress, record_dataset

        info = record_dataset(args.output, episodes=args.episodes, seed=args.seed,
                              max_steps=args.max_steps, image_size=args.image_size,
                              progress=print_progress, force=args.force)
        if args.json:
            print(json.dumps({"output": args.output, "episodes": info["total_episodes"],
                              "rows": info["total_frames"], "fps": info["fps"],
                              "obstacle": sum(e["obstacle"] for e in info["episodes_meta"]),
                              "placed": sum(e["success"] for e in info["episodes_meta"])}))
            return 0
        print(f"{args.output}: {info['total_episodes']} episodes, {info['total_frames']} rows at "
              f"{info['fps']} Hz, {sum(e['obstacle'] for e in info['episodes_meta'])} with the "
              f"obstacle, {sum(e['success'] for e in info['episodes_meta'])} placed")
        return 0


class Train(Command):
    """``spinal-hw train``: behaviour-clone the policy on recorded episodes."""

    name = "train"
    help = "behaviour-clone the policy on recorded episodes"
    description = ("Train the Q-Former, cerebellum and spinal SNN end to end (surrogate gradients, "
                   "L1 on both refinement passes' action chunks) on a LeRobot v2.1 dataset, the "
                   "cortex backbone frozen; the config's 'train' section holds the "
                   "hyper-parameters. Writes OUTPUT/last.pt (resumable), OUTPUT/policy.pt and "
                   "OUTPUT/metrics.json atomically at every checkpoint; the last "
                   "train.holdout_episodes episodes are held out for the offline action error.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--dataset", required=True, type=PATH, help="LeRobot v2.1 dataset directory")
        p.add_argument("--config", required=True, help="YAML config (network, policy, train)")
        output_arg(p, "output directory")
        p.add_argument("--steps", type=COUNT, default=None, help="optimiser steps (train.steps)")
        p.add_argument("--seed", type=SEED, default=None,
                       help="seed of the batch order and the initialisation (train.seed and "
                            "policy.seed)")
        p.add_argument("--qat", action="store_true",
                       help="quantisation-aware training of the spinal SNN (fake-quantised "
                            "inputs and weights, numerics section)")
        p.add_argument("--resume", action="store_true",
                       help="continue OUTPUT/last.pt: optimiser state, step, loss curve")
        p.add_argument("--mapping", default=None, type=PATH,
                       help="dataset mapping YAML (default: picked from meta/info.json)")
        json_arg(p, "print the summary as JSON, no bar")
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from neurovla_host.train import train, with_overrides

        config = with_overrides(load_config(args.config), args.steps, args.seed, args.qat)
        dataset = policy_dataset(args, config)
        summary = train(config, dataset, args.output, resume=args.resume,
                        config_source=str(args.config), progress=not args.json,
                        force=args.force, inputs=[config_file(args.config), args.mapping])
        if args.json:
            print(json.dumps(summary))
        else:
            held = summary["held_out"]
            print(f"{args.output}: step {summary['step']}, loss "
                  f"{summary['loss_first_50_mean']:.4f} (first 50 steps) -> "
                  f"{summary['loss_last_50_mean']:.4f} (last 50)"
                  + (f"; held-out episodes {held['episodes']}: chunk L1 {held['l1']:.4f}, "
                     f"first action {held['l1_first_action']:.4f} (mean-action predictor "
                     f"{held['l1_mean_action']:.4f})" if held else ""))
            print(f"policy: {Path(args.output) / 'policy.pt'} (resume from last.pt, curve in "
                  f"metrics.json)")
        return 0


class Smoothness(Command):
    """``spinal-hw smoothness``: commanded jerk with and without the cerebellum."""

    name = "smoothness"
    help = "commanded jerk with and without the cerebellum"
    description = ("Replay recorded episodes open loop through the policy and report the mean "
                   "absolute commanded acceleration and jerk of its continuous action channels "
                   "with the cerebellum and without it (tokens straight to the spinal SNN, one "
                   "pass), beside the recorded expert's.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        policy_replay_args(p)
        p.add_argument("--channels", default=None,
                       help="comma-separated action channels (default: the q99-normalised ones)")
        json_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from neurovla_host.smoothness import channel_groups, format_report, measure

        # Not a truthiness test: --channels "" is a list of one empty name, refused by
        # channel_groups, not the default.
        channels = ([c.strip() for c in args.channels.split(",")]
                    if args.channels is not None else None)
        # The channels are checked against the mapping before the policy loads (seconds for
        # an upstream-sized one), so a misspelt name is refused at once.
        config, dataset, episodes, policy = _replayed_policy(
            args, check=lambda dataset: channel_groups(dataset, channels))
        report = measure(policy, dataset, episodes, config, channels)
        report.update({"policy": str(args.policy), "dataset": str(args.dataset)})
        print(json.dumps(report) if args.json else format_report(report))
        return 0


def _replayed_policy(args: argparse.Namespace, check=None):
    """The config, dataset, episode list and policy of :func:`policy_replay_args`' options;
    ``check(dataset)``, if given, runs before the policy loads."""
    from neurovla_host.policy import load_policy

    config = load_config(args.config)
    dataset = policy_dataset(args, config)
    episodes = episode_list(args.episodes, [e.index for e in dataset.dataset.episodes],
                            str(dataset.dataset.root))
    if check is not None:
        check(dataset)
    return config, dataset, episodes, load_policy(args.policy, config)


class PolicyLatents(Command):
    """``spinal-hw policy-latents``: a policy's own latents on recorded episodes."""

    name = "policy-latents"
    help = "a policy's own latents on recorded episodes"
    description = ("Run the float policy on recorded episodes and write the spinal SNN's input "
                   "latents [N, T, d_in] of both refinement passes on evenly spread steps "
                   "(numerics.calib_sequences in all), the calibration `spinal-hw cosim` uses; for "
                   "`spinal-hw quantize --calib`.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        policy_replay_args(p)
        output_arg(p, "latents .npy to write")
        json_arg(p, ALWAYS_JSON)
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from neurovla_host.cosim import calibrate
        from neurovla_host.replay import load_episodes

        from ..fsutil import check_output_file, unprovable

        inputs = [args.policy, args.dataset, config_file(args.config), args.mapping]
        check_output_file(args.output, owned=unprovable, force=args.force, what="an .npy array",
                          inputs=inputs)
        config, dataset, episodes, policy = _replayed_policy(args)
        x = calibrate(policy, config, dataset, load_episodes(dataset, episodes, policy, config,
                                                             None))
        save_npy(args.output, x, args.force, inputs=inputs)
        print(json.dumps({"latents": args.output, "shape": list(x.shape), "episodes": episodes}))
        return 0


#: In the order of ``spinal-hw --help``.
COMMANDS = (Cosim, Record, Train, Smoothness, PolicyLatents)
