"""Commands of the hardware: Verilog, its verification, resources and energy, array sizing.

``generate``, ``verify`` (:func:`sim.verify.verify`), ``lockstep``
(:func:`sim.equivalence.lockstep`), ``estimate`` and ``size``
(:func:`spinal_hw.size.search`, its cycles confirmed by :func:`sim.verify.confirm_cycles`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..config import DATAFLOWS, PE_KINDS, read_config
from ..errors import ConfigError, InputError, one_line
from ..paths import cache_dir
from .options import (
    ALWAYS_JSON,
    COUNT,
    INDEX,
    NUMBER,
    PATH,
    RTL_BACKEND_NAMES,
    SEED,
    VECTORS,
    Command,
    array_override,
    check_cache,
    check_family,
    config_file,
    design_artifact,
    family_list,
    force_arg,
    is_size_output,
    json_arg,
    keep_build_arg,
    output_arg,
    sizing_args,
    sizing_inputs,
    synthesize_arg,
)

__all__ = ["COMMANDS", "Estimate", "Generate", "Lockstep", "Size", "Verify"]

#: The ECP5 device ``estimate`` places and routes on without ``--device``.
FMAX_DEVICE = "LFE5U-85F"


class Generate(Command):
    """``spinal-hw generate``: write the accelerator's Verilog for an artifact."""

    name = "generate"
    help = "write the accelerator's Verilog for an artifact"
    description = ("Generate spinal_accel.v, its memory images (mem/*.hex) and spinal_accel.json "
                   "(ports, parameters, memory map). With --shell axi: the AXI shell "
                   "<name>_axi.v (AXI4-Stream tokens and actions, AXI4-Lite registers, irq) "
                   "with its register map (<name>_regs.md, .h, .json), constraints (.xdc, "
                   ".lpf, .pcf), FuseSoC core (.core) and self-checking bench (tb/); its "
                   "memories load mem/*.hex with $readmemh, which --images-only replaces by "
                   "another artifact's of the same topology.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--artifact", required=True, type=PATH)
        p.add_argument("--config", default=None,
                       help="YAML whose 'array' section overrides the artifact's")
        p.add_argument("--shell", default="none",
                       help="none: the bare core (default); axi: the AXI shell around it")
        p.add_argument("--name", default=None,
                       help="prefix of every module (a Verilog identifier; default spinal: "
                            "spinal_accel, spinal_axi)")
        p.add_argument("--images-only", action="store_true",
                       help="replace only the mem/*.hex of the AXI shell already in the output "
                            "directory by the artifact's (same topology, checked): new weights "
                            "for the same Verilog")
        output_arg(p, "output directory")
        json_arg(p, ALWAYS_JSON)
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from quantize.artifact import check_outside, load_artifact
        from spinal_hw.fsutil import check_inputs
        from spinal_hw.generate import generate

        if args.images_only and args.config is not None:
            # The images are built for the array the design was generated with (its JSON's
            # shell.array); an override would be ignored without a word.
            raise InputError("--config: --images-only builds the images for the design's own "
                             "array (give no --config; a new array needs new Verilog)")
        if not args.images_only:
            # generate() replaces the directory whole: it must not be or hold what it reads
            # (-o the artifact itself, with --force), nor lie inside the sealed artifact.
            check_inputs(args.output, [args.artifact, config_file(args.config)])
            check_outside(args.output, args.artifact)
        artifact = load_artifact(args.artifact)
        if args.images_only:
            from spinal_hw.shell.weights import swap_images

            print(json.dumps({"output": args.output,
                              "images": swap_images(artifact, Path(args.output))}))
            return 0
        info = generate(artifact, Path(args.output), array_override(args, artifact),
                        force=args.force, shell=args.shell, name=args.name)
        print(json.dumps({"output": args.output, "top": info["top"],
                          "weight_bits_total": info["weight_bits_total"],
                          "parameters": info["parameters"],
                          # The memory images written (with --shell axi: what the Verilog
                          # loads with $readmemh, and what to replace for new weights).
                          "images": [m["file"] for m in info["memories"].values()]}))
        return 0


class Verify(Command):
    """``spinal-hw verify``: RTL vs golden model on random vectors."""

    name = "verify"
    help = "RTL vs golden model on random vectors"
    description = ("Simulate the artifact's RTL on random latent vectors and compare every action, "
                   "every per-layer spike count and the cycle count with the golden model and the "
                   "cycle model. Exit status 0 when all agree, 1 when not, 2 on bad input.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--artifact", required=True, type=PATH)
        p.add_argument("--sim", required=True, choices=list(RTL_BACKEND_NAMES))
        p.add_argument("--vectors", type=VECTORS, default=100)
        p.add_argument("--seed", type=SEED, default=0)
        p.add_argument("--config", default=None,
                       help="YAML whose 'array' section overrides the artifact's")
        p.add_argument("--waves", default=None,
                       help="dump a waveform (.vcd or .fst) of vector --vector only; with "
                            "--sim verilator-axi also a GTKWave save file (.gtkw) beside it "
                            "grouping the streams, the register bus and the sequencer state")
        p.add_argument("--vector", type=INDEX, default=None,
                       help="the vector --waves records (default 0)")
        p.add_argument("--family", default="xilinx7",
                       help="device family of the energy figures "
                            "(spinal_hw/configs/energy/<family>.yaml)")
        synthesize_arg(p)
        json_arg(p)
        keep_build_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from neurovla_host.report import resource_lines
        from quantize.artifact import load_artifact
        from sim.verify import verify

        if args.waves == "":
            # Not a truthiness test below: an empty path would verify without a waveform.
            raise InputError("--waves: expected a waveform path ending in .vcd or .fst, "
                             "not ''")
        if args.vector is not None and not args.waves:
            # It picks the one vector the waveform records; without one every vector runs.
            raise InputError(f"--vector {args.vector}: picks the vector --waves records; "
                             f"give --waves too (without it every vector is verified)")
        # Before the simulation, whose energy figures it is for.
        check_family(args.family)
        if args.waves is not None:
            from spinal_hw.fsutil import check_writable

            # The simulator writes the waveform itself, at the end: a folder that is missing
            # or refuses files failed after the run (verilator: an internal error), naming
            # the waveform's hidden sibling.
            check_writable(args.waves, f"--waves: {args.waves}")
        artifact = load_artifact(args.artifact)
        out = verify(artifact, args.sim, vectors=args.vectors, seed=args.seed,
                     array=array_override(args, artifact), waves=args.waves,
                     vector=args.vector or 0, family=args.family, synthesize=args.synthesize,
                     keep_build=args.keep_build)
        if args.json:
            print(json.dumps(out))
        else:
            for key, value in out.items():
                if key not in ("resources", "energy_per_family"):
                    print(f"{key:>28}: {value}")
            for label, text in resource_lines(out):
                print(f"{label:>28}: {text}")
        return 0 if out["bit_exact"] and out["cycle_model_exact"] else 1


def _power_of_two(text: str) -> int:
    # Not COUNT's: its "must be >= 1" for 0 said that 1 was taken.
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 2 or value & (value - 1):
        raise argparse.ArgumentTypeError(f"expected a power of two of at least 2, not {text!r}")
    return value


def _cycles(text: str) -> int:
    from sim.equivalence import MAX_CYCLES

    value = COUNT(text)
    # The bench counts cycles in 64 bits and would saturate a larger count silently.
    if value > MAX_CYCLES:
        raise argparse.ArgumentTypeError(f"must be at most 2**63 - 1, not {text}")
    return value


class Lockstep(Command):
    """``spinal-hw lockstep``: two generated designs, every output compared every cycle."""

    name = "lockstep"
    help = "two generated designs in lockstep, every output compared every cycle"
    description = ("Run two `generate` output directories side by side in one Verilator model "
                   "on the same random inputs (token words and handshakes, random resets, a "
                   "memory answering the external weight port) and compare every output port on "
                   "every cycle (sim/equivalence.py): a check that a generator change or another "
                   "configuration builds the same circuit. Exit status 0 when every output "
                   "agreed on every cycle, 1 at the first cycle where one did not, 2 on bad "
                   "input (a directory without a design, designs with other ports).")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("first", type=PATH, help="a `spinal-hw generate` output directory")
        p.add_argument("second", type=PATH, help="another, with the same ports")
        p.add_argument("--cycles", type=_cycles, default=1_000_000)
        p.add_argument("--seed", type=SEED, default=1, help="of the random inputs")
        p.add_argument("--reset-every", type=_power_of_two, default=1 << 16,
                       help="a reset drawn once in this many cycles on average (a power of two)")
        json_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from sim.equivalence import lockstep

        out = lockstep(args.first, args.second, args.cycles, args.seed,
                       reset_every=args.reset_every).to_dict()
        if args.json:
            print(json.dumps(out))
        else:
            for key, value in out.items():
                print(f"{key:>15}: {value}")
        return 0 if out["equal"] else 1


class Estimate(Command):
    """``spinal-hw estimate``: LUT/FF/BRAM/DSP by synthesis, Fmax, energy."""

    name = "estimate"
    help = "LUT/FF/BRAM/DSP by synthesis, Fmax, energy"
    description = ("Synthesise the design's Verilog with the pinned Yosys for each family (per "
                   "block and in total), place and route it on an ECP5 device with nextpnr for an "
                   "Fmax, and give the analytic model's figures and the energy per inference of "
                   "the golden-model activity. Results are cached by content hash under --cache. "
                   "With --shell axi: the AXI shell's design (spinal-hw generate --shell axi), "
                   "the core's blocks and a shell block, without place and route.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--config", required=True,
                       help="YAML config: the network (without --artifact; beside one, a "
                            "network or numerics field other than the artifact's is refused) "
                            "and the array")
        p.add_argument("--artifact", default=None, type=PATH,
                       help="quantised artifact (default: an untrained seed-0 network of the "
                            "config, as `make rtl` builds)")
        p.add_argument("--families", default="xilinx7,ecp5,ice40",
                       help="comma-separated families (xilinx7, ecp5, ice40)")
        p.add_argument("--device", default=None,
                       help=f"ECP5 device for nextpnr's Fmax (spinal_hw/configs/devices.yaml; "
                            f"default {FMAX_DEVICE})")
        p.add_argument("--no-fmax", action="store_true",
                       help="skip place and route (so no --device)")
        p.add_argument("--shell", default="none",
                       help="none: the bare core (default); axi: the AXI shell around it "
                            "(spinal_axi: the core's blocks plus a shell block, the model's "
                            "shell block beside the core's; no place and route, so no "
                            "--device: its ports are not the bare core's)")
        p.add_argument("--columns", type=COUNT, default=None,
                       help="array columns (default: the config's array.columns)")
        p.add_argument("--dataflow", default=None, choices=DATAFLOWS,
                       help="array dataflow (default: the config's array.dataflow)")
        p.add_argument("--neuron-share", type=COUNT, default=None,
                       help="columns per neuron unit (default: the config's "
                            "array.neuron_share)")
        p.add_argument("--pe", default=None, choices=PE_KINDS,
                       help="what the PEs do: multiply, or add one bit-plane of the operand "
                            "per cycle (bit_serial; default: the config's array.pe)")
        p.add_argument("--cache", default=str(cache_dir("estimate")),
                       help="cache directory (default $SPINAL_HW_CACHE/estimate)")
        p.add_argument("--vectors", type=VECTORS, default=64,
                       help="synthetic latent sequences for the energy figures")
        json_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from spinal_hw.estimate import estimate, format_estimate, shell_top
        from spinal_hw.params import HardwareParams

        # Before the config and the network are built.
        shell_top(args.shell)
        if args.device is not None and (args.no_fmax or args.shell != "none"):
            # Without place and route the device would be ignored, a wrong name unread.
            skips = "--no-fmax skips" if args.no_fmax else "--shell axi has no"
            raise InputError(f"--device {args.device}: {skips} place and route, which is all "
                             f"--device is for (give one or the other)")
        check_cache(args.cache, args.artifact)
        families = family_list(args.families)
        config, given = read_config(args.config)
        artifact = design_artifact(args.artifact, config, args.config, given)
        import dataclasses

        # One replace, validated once: columns and neuron_share must agree together.
        overrides = {k: getattr(args, k) for k in ("columns", "dataflow", "neuron_share", "pe")
                     if getattr(args, k) is not None}
        try:
            array = dataclasses.replace(config.array, **overrides)
        except ConfigError as err:
            # ArrayConfig's rule, named as the options that broke it: the config's array
            # passed it when the config was read.
            given = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in overrides.items())
            raise InputError(f"{given}: {one_line(err)}") from None
        hw = HardwareParams.from_artifact(artifact, array)
        device = (None if args.no_fmax or args.shell != "none" else
                  args.device if args.device is not None else FMAX_DEVICE)
        result = estimate(hw, families, device, args.cache, args.vectors, shell=args.shell)
        result["design"]["pe"] = hw.array.pe
        result["design"]["config"] = args.config
        result["design"]["artifact"] = args.artifact or "untrained network (seed 0) of --config"
        print(json.dumps(result) if args.json else format_estimate(result))
        return 0


class Size(Command):
    """``spinal-hw size``: the smallest array that meets a latency budget, or (``--fastest``)
    the fastest that fits a device."""

    name = "size"
    help = "the smallest array that meets a latency budget, or the fastest that fits a device"
    description = ("Search the array shapes (columns, dataflow, neuron share, PE kind, where the "
                   "weights live) for the one with the fewest estimated LUTs (analytic "
                   "model) that meets the latency budget at the given activity (worst case by "
                   "default) and fits the device, or with --fastest for the fastest that fits "
                   "--device and what stops a faster one; write size.json and pareto.png "
                   "(latency vs LUTs, colour = energy) to --output and confirm the chosen "
                   "point's cycles in an RTL simulation. Exit status 2 naming the binding "
                   "constraint when nothing meets the budget or fits the device.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        sizing_args(p)
        goal = p.add_mutually_exclusive_group(required=True)
        goal.add_argument("--latency-budget-ms", type=NUMBER,
                          help="the smallest design within this latency")
        goal.add_argument("--fastest", action="store_true",
                          help="the fastest design that fits --device, and what stops a "
                               "faster one")
        p.add_argument("--sim", default="verilator", choices=[*RTL_BACKEND_NAMES, "none"],
                       help="simulator that confirms the chosen point's cycles")
        p.add_argument("--confirm-vectors", type=VECTORS, default=4)
        p.add_argument("--seed", type=SEED, default=0)
        output_arg(p, "output directory")
        json_arg(p)
        force_arg(p)
        keep_build_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from quantize.artifact import check_outside
        from spinal_hw.config import ArrayConfig
        from spinal_hw.fsutil import atomic_directory, check_output_dir
        from spinal_hw.size import plot_pareto, search, search_fastest

        inputs = [config_file(args.config), args.artifact, args.activity]
        out = check_output_dir(args.output, owned=is_size_output, force=args.force,
                               what="a size sweep (size.json)", inputs=inputs)
        check_outside(out, args.artifact)
        got = sizing_inputs(args)
        config, dev, family = got["config"], got["dev"], got["family"]
        artifact, act, described = got["artifact"], got["activity"], got["described"]
        space = (args.max_columns, got["dataflows"], args.weights, got["shares"], got["pes"])
        if args.sim == "verilator-axi" and args.weights == "external":
            from spinal_hw.shell.axi_master import AXI_DATA_BITS

            # Before the sweep, not after it: the chosen point streams its weights through
            # the shell's read master, whatever it is. The refusal names where the width
            # came from, the option or the config file's key, for that is what to change.
            bus = config.array.external_bus_bits
            if bus not in AXI_DATA_BITS:
                where = (f"--external-bus-bits {bus}: not" if args.external_bus_bits is not None
                         else f"{config_file(args.config)}: array.external_bus_bits: {bus} is "
                              f"not")
                raise InputError(f"{where} a data width the AXI4 read master takes; expected "
                                 f"one of {', '.join(map(str, AXI_DATA_BITS))} with --sim "
                                 f"verilator-axi --weights external")
        if args.fastest:
            result = search_fastest(artifact, config, family, dev, act, *space)
            goal = f"fastest within {dev['name']}"
        else:
            result = search(artifact, config, args.latency_budget_ms, family, dev, act, *space)
            goal = f"budget {args.latency_budget_ms:g} ms"
        chosen = result["chosen"]
        result.update({"budget_ms": args.latency_budget_ms, "clock_mhz": config.array.clock_mhz,
                       "family": family, "device": dev, "activity": described})
        if args.sim != "none":
            from sim.verify import confirm_cycles

            result["rtl_check"] = confirm_cycles(artifact, args.sim,
                                                 ArrayConfig(**chosen["array"]),
                                                 args.confirm_vectors, args.seed,
                                                 keep_build=args.keep_build)

        def fill(root: Path) -> None:
            (root / "size.json").write_text(json.dumps(result, indent=2) + "\n")
            plot_pareto(result["points"], chosen, root / "pareto.png",
                        f"{args.config}: {goal} at "
                        f"{config.array.clock_mhz:g} MHz, {described}")

        atomic_directory(out, fill, owned=is_size_output, force=args.force,
                         what="a size sweep (size.json)", inputs=inputs)
        if args.json:
            print(json.dumps({k: v for k, v in result.items() if k != "points"}))
        else:
            within = ("" if args.fastest else f" <= {args.latency_budget_ms:g} ms")
            print(f"chosen: {chosen['columns']} columns ({chosen['pes']} {chosen['pe']} PEs, "
                  f"{chosen['neuron_share']} per neuron unit, "
                  f"{chosen['dataflow']}, weights {chosen['weights']}), "
                  f"{chosen['latency_ms']:.4g} ms{within}, "
                  f"{chosen['lut']:.0f} LUTs, {chosen['energy_uj']:.4g} uJ ({family}); "
                  f"sweep and figure in {out}")
            if args.fastest:
                print(f"binding: {result['binding']['text']}")
                # The overshoot is the model's too: where it extrapolates, say so.
                for caveat in result["binding"].get("next_faster", {}).get("model_caveats", []):
                    print(f"resource model caveat on that design: {caveat}")
            for caveat in chosen["model_caveats"]:
                print(f"resource model caveat: {caveat}")
        check = result.get("rtl_check")
        return 0 if check is None or check["cycles_equal"] else 1


#: In the order of ``spinal-hw --help``.
COMMANDS = (Generate, Verify, Lockstep, Estimate, Size)
