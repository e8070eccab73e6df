"""``spinal-hw explore``: ``size``, then its best candidates confirmed by synthesis.

The sizing is :func:`spinal_hw.size.search` as ``spinal-hw size`` runs it; the ``--top``
best points of its Pareto front (:func:`spinal_hw.size.pareto_front`) are then synthesised
on ``--families`` through the executor (:mod:`spinal_hw.executor`, ``--scheduler``) by
:func:`spinal_hw.size.confirm_by_synthesis`, and with ``--fmax-device`` placed and routed on
that ECP5 device once per ``--seeds`` seed (:func:`spinal_hw.estimate.fmax_seeds`). Also
:func:`scheduler_arg`, the ``--scheduler`` option of every command that uses the executor.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import InputError
from ..paths import cache_dir
from .options import (
    COUNT,
    NUMBER,
    Command,
    check_cache,
    config_file,
    family_list,
    force_arg,
    is_size_output,
    json_arg,
    output_arg,
    sizing_args,
    sizing_device,
    sizing_inputs,
)

__all__ = ["COMMANDS", "Explore", "scheduler_arg"]


def _scheduler(text: str) -> str:
    # Blank is not a scheduler: resolve_scheduler would read it as none given and take
    # dask-local, not even $SPINAL_HW_SCHEDULER.
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected local, dask-local or tcp://HOST:PORT, "
                                         f"not {text!r}")
    return text


def scheduler_arg(p: argparse.ArgumentParser, tasks: str = "syntheses",
                  default: str = "dask-local") -> None:
    """``--scheduler`` (:func:`spinal_hw.executor.resolve_scheduler`); ``tasks`` names what
    it spreads, ``default`` is the command's scheduler without it or the environment's
    (cosim's is ``local``, as :func:`neurovla_host.cosim.cosimulate` says why)."""
    local = ("one after another in this process" if tasks == "episodes"
             else "a thread pool, no Dask")

    def marked(name: str) -> str:
        return "; the default" if name == default else ""

    p.add_argument("--scheduler", default=None, type=_scheduler,
                   help=f"where the {tasks} run: dask-local (a local Dask cluster, one worker "
                        f"process per core{marked('dask-local')}), local ({local}"
                        f"{marked('local')}) or tcp://HOST:PORT of a running `dask scheduler` "
                        f"(default: $SPINAL_HW_SCHEDULER, else {default})")


#: The placement seeds of ``--fmax-device`` without ``--seeds``.
DEFAULT_SEEDS = (1, 2, 3)


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, not "
                                         f"{text!r}") from None
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"expected distinct whole numbers >= 0, not {text!r}")
    return seeds


class Explore(Command):
    """``spinal-hw explore``: size the array, then synthesise the best candidates."""

    name = "explore"
    help = "size the array, then confirm its best candidates by synthesis"
    description = ("Search the array shapes as `spinal-hw size` does (analytic model), then "
                   "synthesise the --top best points of the Pareto front (LUTs vs latency, "
                   "within the budget and the device) on --families through the executor "
                   "(--scheduler), reporting the model's error on each; with --fmax-device, "
                   "place and route them on that ECP5 device once per --seeds seed (best and "
                   "median Fmax). Writes size.json (the sweep, with 'synthesised') and "
                   "pareto.png (synthesised points ringed, their synthesised LUTs crossed) to "
                   "--output. Exit status 2 naming the binding constraint when nothing meets "
                   "the budget.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        sizing_args(p)
        p.add_argument("--latency-budget-ms", type=NUMBER, required=True)
        p.add_argument("--top", type=COUNT, default=3,
                       help="Pareto candidates to synthesise, fewest LUTs first (default 3)")
        p.add_argument("--families", default=None,
                       help="families to synthesise them on, comma-separated (default: the "
                            "sizing's family)")
        p.add_argument("--fmax-device", default=None,
                       help="ECP5 device to place and route the candidates on (needs ecp5 "
                            "among --families)")
        p.add_argument("--seeds", type=_seeds, default=None,
                       help="placement seeds of --fmax-device, comma-separated (default "
                            f"{','.join(map(str, DEFAULT_SEEDS))}; only with --fmax-device)")
        p.add_argument("--cache", default=str(cache_dir("estimate")),
                       help="synthesis cache (default $SPINAL_HW_CACHE/estimate)")
        scheduler_arg(p)
        output_arg(p, "output directory")
        json_arg(p)
        force_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from quantize.artifact import check_outside
        from spinal_hw.estimate import TOOLS, family, fmax_seeds, pnr_device
        from spinal_hw.executor import open_pool, resolve_scheduler
        from spinal_hw.fsutil import atomic_directory, check_output_dir
        from spinal_hw.size import (
            confirm_by_synthesis,
            pareto_front,
            plot_pareto,
            search,
        )

        inputs = [config_file(args.config), args.artifact, args.activity]
        out = check_output_dir(args.output, owned=is_size_output, force=args.force,
                               what="a size sweep (size.json)", inputs=inputs)
        check_outside(out, args.artifact)
        check_cache(args.cache, args.artifact)
        # The device and the family it implies, read and checked once: before the synthesis
        # options that name families, and given to sizing_inputs below.
        dev, modelled = sizing_device(args)
        family(modelled)
        families = (list(family_list(args.families)) if args.families is not None
                    else [modelled])
        for name in families:
            family(name)
        if args.fmax_device is not None:
            args.fmax_device = pnr_device(args.fmax_device)["name"]
            if "ecp5" not in families:
                raise InputError("--fmax-device needs ecp5 among --families")
        elif args.seeds is not None:
            # Without place and route the seeds would be ignored without a word, as estimate
            # refuses --device with --no-fmax.
            raise InputError(f"--seeds {','.join(map(str, args.seeds))}: placement seeds of "
                             f"--fmax-device, which is not given (give both, or neither)")
        seeds = args.seeds if args.seeds is not None else DEFAULT_SEEDS
        resolve_scheduler(args.scheduler)
        got = sizing_inputs(args, (dev, modelled))
        config, artifact, act = got["config"], got["artifact"], got["activity"]
        described = got["described"]
        result = search(artifact, config, args.latency_budget_ms, modelled, dev, act,
                        args.max_columns, got["dataflows"], args.weights, got["shares"],
                        got["pes"])
        chosen = result["chosen"]
        result.update({"budget_ms": args.latency_budget_ms, "clock_mhz": config.array.clock_mhz,
                       "family": modelled, "device": dev, "activity": described})
        front = pareto_front(result["points"])[:args.top]
        candidates = [result["points"][i] for i in front]
        needs = [TOOLS["yosys"]] + ([TOOLS["nextpnr-ecp5"]] if args.fmax_device else [])
        with open_pool(args.scheduler, needs=needs) as pool:
            synthesised = confirm_by_synthesis(artifact, candidates, families, args.cache,
                                               pool, progress=True)
            if args.fmax_device is not None:
                for entry in synthesised:
                    where_ecp5 = entry["families"]["ecp5"]["entry"]
                    ecp5 = {"total": _ecp5_total(where_ecp5), "entry": where_ecp5}
                    fmax = fmax_seeds(ecp5, args.fmax_device, config.array.clock_mhz,
                                      seeds, pool, progress=True)
                    entry["fmax"] = {k: v for k, v in fmax.items() if k != "runs"} | {
                        "runs": [{k: r.get(k) for k in ("seed", "fmax_mhz", "fits",
                                                        "cached", "seconds")}
                                 for r in fmax["runs"]]}
            where = pool.describe()
        for i, entry in zip(front, synthesised, strict=True):
            result["points"][i]["synthesised"] = True
            entry["rank"] = front.index(i)
        result.update({"pareto_front": front, "synthesised": synthesised,
                       "synthesised_on": where})

        def fill(root: Path) -> None:
            (root / "size.json").write_text(json.dumps(result, indent=2) + "\n")
            plot_pareto(result["points"], chosen, root / "pareto.png",
                        f"{args.config}: budget {args.latency_budget_ms:g} ms at "
                        f"{config.array.clock_mhz:g} MHz, {described}", synthesised,
                        modelled)

        atomic_directory(out, fill, owned=is_size_output, force=args.force,
                         what="a size sweep (size.json)", inputs=inputs)
        if args.json:
            print(json.dumps({k: v for k, v in result.items() if k != "points"}))
            return 0
        print(f"chosen: {chosen['columns']} columns ({chosen['pes']} PEs, "
              f"{_share(chosen['array'])}{chosen['dataflow']}, weights {chosen['weights']}), "
              f"{chosen['latency_ms']:.4g} ms <= {args.latency_budget_ms:g} ms, "
              f"{chosen['lut']:.0f} LUTs by the model ({modelled}); sweep and figure in "
              f"{out}")
        print(f"synthesised the top {len(front)} of the Pareto front on {', '.join(families)} "
              f"({where}):")
        for entry in synthesised:
            for fam, res in entry["families"].items():
                err = ", ".join(f"{r} {res['synthesis'][r]:g} vs model {res['model'][r]:g} "
                                f"({res['relative_error'][r]:+.1%})"
                                for r in ("lut", "ff", "dsp"))
                print(f"  {entry['columns']:>3} columns ({_share(entry['array'])}"
                      f"{entry['dataflow']}) {fam:8} {err}"
                      f"{' (cached)' if res['cached'] else ''}")
            if "fmax" in entry:
                f = entry["fmax"]
                print(f"  {'':>3}         Fmax on {args.fmax_device}: "
                      + (f"best {f['best_mhz']:.1f} MHz, median {f['median_mhz']:.1f} MHz "
                         f"over seeds {','.join(map(str, f['seeds']))}" if f["fits"]
                         else "does not fit"))
        return 0


def _share(array: dict) -> str:
    """``"4 per neuron unit, "`` for shared neuron units, else nothing."""
    share = array.get("neuron_share", 1)
    return f"{share} per neuron unit, " if share > 1 else ""


def _ecp5_total(entry: str) -> dict:
    """The ECP5 synthesis totals of a cache entry (what :func:`fmax_seeds` checks against the
    device)."""
    return json.loads((Path(entry) / "result.json").read_text())["total"]


#: In the order of ``spinal-hw --help``.
COMMANDS = (Explore,)
