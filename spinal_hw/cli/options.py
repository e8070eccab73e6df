"""What the commands share: the parser, option types and options, output probes, paths.

A command (:class:`Command`, Glasgow's applets are the model) is a class with its name, its
help texts, ``add_arguments(parser)`` and ``run(args) -> exit status``; its logic lives in
the library, so ``run`` only reads options, calls it and prints.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import numpy as np

import sim.backends  # noqa: F401  (registers the RTL backends)
from neurovla_host.recorder import DEFAULT_SAMPLE
from quantize.backends import backend_names

from ..config import read_config
from ..errors import InputError, one_line
from ..paths import CONFIGS, POLICY, config_path

__all__ = ["ALWAYS_JSON", "BACKEND_NAMES", "COUNT", "DEFAULT_CONFIG", "DEFAULT_DATASET",
           "DEFAULT_POLICY", "EXIT_BAD_INPUT", "EXIT_INTERNAL", "INDEX", "INPUT_FILE",
           "MAX_VECTORS", "NUMBER", "PATH", "RTL_BACKEND_NAMES", "SEED", "SEQUENCES",
           "SPIKE_RATE", "VECTORS", "WHOLE", "Command", "Parser", "array_override",
           "check_beside_artifact", "check_cache", "check_family", "config_file",
           "design_artifact", "episode_list", "family_list", "force_arg", "is_run_result",
           "is_size_output", "json_arg", "keep_build_arg", "number", "output_arg",
           "policy_dataset", "policy_replay_args", "save_npy", "shown", "sizing_args",
           "sizing_device", "sizing_family", "sizing_inputs", "synthesize_arg"]

#: The backends ``run`` and ``cosim`` accept and the RTL ones (simulators) ``verify`` and
#: ``size`` accept: the one registry's (importing sim.backends registers the RTL ones).
BACKEND_NAMES = backend_names()
RTL_BACKEND_NAMES = backend_names(rtl=True)
#: Exit statuses: 0 agreed, 1 ran but disagreed (not bit-exact), 2 bad input, 3 a bug.
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3

#: The trajectories ``cosim`` reads without ``--dataset``: the project's own recorded sample.
DEFAULT_DATASET = DEFAULT_SAMPLE
#: The policy ``cosim`` runs without ``--policy`` (``make policy`` writes it).
DEFAULT_POLICY = POLICY
DEFAULT_CONFIG = CONFIGS / "compact.yaml"


class Command:
    """One sub-command: ``name``, ``help`` (one line in ``spinal-hw --help``),
    ``description`` (its own ``--help``), :meth:`add_arguments` and :meth:`run`."""

    name: ClassVar[str]
    help: ClassVar[str]
    description: ClassVar[str]

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        """Add the command's options to its parser ``p``."""
        raise NotImplementedError

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        """Run with the parsed ``args``; the exit status (0, or 1 for "ran, not bit-exact")."""
        raise NotImplementedError


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (argparse prints the usage first)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} "
                                  f"(see {self.prog} --help)\n")


def number(kind: type, low: float | None = None, high: float | None = None, what: str = ""):
    """An argparse ``type`` that accepts ``kind`` values in ``[low, high]``; without ``low``
    any ``kind`` value (NaN and infinity included), for an option whose library function
    checks and names its range itself."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what or kind.__name__}, "
                                             f"not {text!r}") from None
        if low is None:
            return value
        if value != value or value < low or (high is not None and value > high):
            show = (lambda v: f"{v:g}") if kind is float else str
            bound = f"in [{show(low)}, {show(high)}]" if high is not None else f">= {show(low)}"
            raise argparse.ArgumentTypeError(f"must be {bound}, not {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


#: Option types: counts of at least one, counts from zero, seeds. The range of an option
#: whose library function checks it itself (a latency budget, a clock) is left to it
#: (:data:`WHOLE`, :data:`NUMBER`).
COUNT = number(int, 1, what="a whole number")
INDEX = number(int, 0, what="a whole number")
SEED = number(int, 0, 2 ** 32 - 1, what="a whole number")


#: A whole number whose range its library function checks and names itself (record's
#: --episodes, --max-steps, --image-size): parsed in the words of :func:`number`, not
#: argparse's "invalid int value".
WHOLE = number(int, what="a whole number")
#: A number whose range its library function checks and names itself (--clock-mhz:
#: ArrayConfig's clock rule, [0.001, 1000]; --latency-budget-ms: size.search, finite and
#: > 0), not argparse's "invalid float value". NaN and infinity are left to those range
#: checks too, which refuse them naming the range, and which a library caller meets as well.
NUMBER = number(float, what="a number")


def _spike_rate(text: str) -> float:
    """A spike probability per neuron and step in ``(0, 1]``: 0 is no activity to size for,
    which Activity.at_rate refused after a parser that said 0 was taken ("must be in
    [0, 1]")."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, not {text!r}") from None
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], not {text}")
    return value


_spike_rate.__name__ = "float"
#: The option type of ``--spike-rate``.
SPIKE_RATE = _spike_rate

#: The most synthetic vectors one command draws (verify --vectors, size --confirm-vectors,
#: estimate --vectors). They are drawn and run through the golden model at once, some 40 KiB
#: each for the compact network (measured from 10**3 to 4 * 10**4; more for a larger one),
#: and simulated at some 5 ms each on Verilator, 5 s on Amaranth: 10**5 is about 4 GB and
#: 8 minutes of Verilator, where 10**8 was killed by the kernel's OOM killer unannounced.
MAX_VECTORS = 100_000


def _at_most(limit: int, why: str):
    """The option type of a :data:`COUNT` of at most ``limit`` (``why`` says why)."""
    def parse(text: str) -> int:
        value = COUNT(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"must be at most {limit} ({why}), not {text}")
        return value

    parse.__name__ = "int"
    return parse


#: A count of synthetic vectors to simulate: a :data:`COUNT` of at most :data:`MAX_VECTORS`.
VECTORS = _at_most(MAX_VECTORS, "the vectors are drawn and simulated in memory, at once")
#: A count of synthetic latent sequences to write (``latents -n``), as bounded: 10**8 of the
#: compact network's would be 100 GB of float32 drawn at once.
SEQUENCES = _at_most(MAX_VECTORS, "the sequences are drawn in memory, at once")


def _output_path(text: str) -> str:
    # An empty path resolves to the working directory, and a refusal would then name "";
    # an optional input given so read as left out (size --activity '' sized for the worst
    # case, cosim --artifact '' quantised anew).
    if not text:
        raise argparse.ArgumentTypeError(f"expected a path, not {text!r}")
    return text


#: The option type of a path a command reads or writes: not empty.
PATH = _output_path


def _input_file(text: str) -> str:
    from ..config import not_seekable

    text = _output_path(text)
    # A .npy array, a checkpoint or a run result: a FIFO (--latents <(...), a mkfifo) was
    # opened and waited on forever for a writer, or read in part.
    refusal = not_seekable(text, "it")
    if refusal:
        raise argparse.ArgumentTypeError(refusal)
    return text


#: The option type of a binary file a command reads (latents, a checkpoint, a run result):
#: a :data:`PATH` that is no FIFO, device or socket.
INPUT_FILE = _input_file


def output_arg(p: argparse.ArgumentParser, help: str) -> None:
    """The output of a command that writes one: ``-o/--output`` on every command, ``--out``
    its alias (the spelling of four commands before they were made one)."""
    p.add_argument("-o", "--output", "--out", dest="output", required=True, metavar="OUTPUT",
                   type=_output_path, help=help)


def json_arg(p: argparse.ArgumentParser, help: str = "print the result as JSON") -> None:
    """``--json`` of a command that prints a result."""
    p.add_argument("--json", action="store_true", help=help)


#: The ``--json`` help of a command whose printed summary is JSON with or without it.
ALWAYS_JSON = "the summary printed is JSON with or without it"


def force_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true",
                   help="replace an existing output that this command did not write (a file "
                        "is never replaced by a directory, nor a directory by a file)")


def synthesize_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--synthesize", action="store_true",
                   help="the design's LUT/FF/BRAM/DSP per family from Yosys, as `spinal-hw "
                        "estimate` synthesises them (cached in $SPINAL_HW_CACHE/estimate; "
                        "minutes when cold), instead of the analytic model")


def keep_build_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--keep-build", action="store_true",
                   help="keep the simulator's scratch directory (kept anyway, and named, "
                        "when the simulation fails)")


def sizing_args(p: argparse.ArgumentParser) -> None:
    """The search space and activity of ``size`` and ``explore`` (:func:`sizing_inputs`)."""
    from ..config import DATAFLOWS, NEURON_SHARES, PE_KINDS, WEIGHT_PLACEMENTS

    p.add_argument("--config", required=True,
                   help="YAML config or a shipped config's name: the network (without "
                        "--artifact; beside one, a network or numerics field other than the "
                        "artifact's is refused) and the array's clock and bus")
    p.add_argument("--artifact", default=None, type=PATH,
                   help="quantised artifact (default: an untrained seed-0 network of --config)")
    p.add_argument("--clock-mhz", type=NUMBER, default=None,
                   help="clock (default: the config's array.clock_mhz)")
    p.add_argument("--external-bus-bits", type=COUNT, default=None,
                   help="data width of the external weight port of the streamed designs "
                        "(default: the config's array.external_bus_bits)")
    p.add_argument("--device", default=None, help="device of spinal_hw/configs/devices.yaml")
    p.add_argument("--family", default=None,
                   help="family of the resource and energy models without --device "
                        "(default xilinx7; with --device, the device's)")
    p.add_argument("--utilisation", type=NUMBER, default=None,
                   help="share of --device's LUTs and FFs a design may take, in (0, 1] "
                        "(default 1: all of them), the rest left to place and route")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--activity", default=None, type=INPUT_FILE,
                       help="latents .npy [N, T, d_in]: size for the golden model's activity")
    group.add_argument("--spike-rate", type=SPIKE_RATE, default=None,
                       help="independent spike probability per neuron and step")
    p.add_argument("--max-columns", type=COUNT, default=None)
    p.add_argument("--dataflow", default=",".join(DATAFLOWS),
                   help="dataflows to search, comma-separated (default: all)")
    p.add_argument("--pe", default=",".join(PE_KINDS),
                   help="PE kinds to search, comma-separated: multiply (a DSP each where "
                        "the family has them), bit_serial (adders, one bit-plane of the "
                        "operand per cycle) (default: all)")
    p.add_argument("--weights", default="auto", choices=WEIGHT_PLACEMENTS,
                   help="weights on chip, through the external port, or on chip unless "
                        "they exceed the device's block RAM (auto)")
    p.add_argument("--neuron-share", default=",".join(map(str, NEURON_SHARES)),
                   help="columns per neuron unit to search, comma-separated (default: "
                        "%(default)s)")


def sizing_family(args: argparse.Namespace, dev: dict | None) -> str:
    """The family ``size`` and ``explore`` model: ``--device``'s, else ``--family``'s (by
    default xilinx7); a ``--family`` the device contradicts is refused, not ignored, and
    so is one that is no family (``''`` included), naming the option (:func:`check_family`)."""
    # Not a truthiness test: --family '' is refused, not the default.
    if args.family is not None:
        check_family(args.family)
    if dev is None:
        return args.family if args.family is not None else "xilinx7"
    if args.family is not None and args.family != dev["family"]:
        raise InputError(f"--family {args.family}: --device {dev['name']} is an "
                         f"{dev['family']} device (give the device alone, or its family)")
    return dev["family"]


def check_family(name: str) -> str:
    """``name`` if it is a family of the resource and energy models, else refused naming
    ``--family``: not by the first model that lacks it, after the work (size named
    calibration.json, verify an energy file, after the whole simulation)."""
    from ..estimate import FAMILIES

    if name not in FAMILIES:
        raise InputError(f"--family {name!r}: expected one of {', '.join(FAMILIES)}")
    return name


def family_list(text: str) -> tuple[str, ...]:
    """The families of a comma-separated ``--families``, refused when it names none
    (``''`` or ``','``: not the default the option has when left out) or one twice."""
    from ..estimate import FAMILIES

    families = tuple(f.strip() for f in text.split(",") if f.strip())
    if not families:
        raise InputError(f"--families: expected one or more of {', '.join(FAMILIES)}, "
                         f"comma-separated, not {text!r}")
    # A family given twice was synthesised (and placed and routed) twice, its figures
    # listed twice; refused as --seeds and --episodes refuse theirs.
    twice = _repeated(families)
    if twice is not None:
        raise InputError(f"--families: {twice} is given twice")
    # estimate.family's own refusal named no option ("unknown device family 'foo'").
    unknown = next((f for f in families if f not in FAMILIES), None)
    if unknown is not None:
        raise InputError(f"--families: unknown device family {unknown!r} (expected one or "
                         f"more of {', '.join(FAMILIES)}, comma-separated)")
    return families


def _repeated(items: Sequence):
    """The first item of ``items`` that an earlier one equals, or ``None``."""
    return next((x for i, x in enumerate(items) if x in items[:i]), None)


def sizing_device(args: argparse.Namespace) -> tuple[dict | None, str]:
    """``--device`` read (None without it) and the family modelled (:func:`sizing_family`):
    for a command that needs them before :func:`sizing_inputs`, which it then gives them."""
    from ..estimate import device

    # Not a truthiness test: --device '' is an unknown device, not none.
    dev = device(args.device) if args.device is not None else None
    return _usable(args, dev), sizing_family(args, dev)


def _usable(args: argparse.Namespace, dev: dict | None) -> dict | None:
    """``dev`` cut to ``--utilisation`` (:func:`spinal_hw.size.usable_device`), refused
    without a device."""
    from ..size import usable_device

    if args.utilisation is None:
        return dev
    if dev is None:
        raise InputError("--utilisation needs --device (a share of what?)")
    return usable_device(dev, args.utilisation)


def sizing_inputs(args: argparse.Namespace,
                  target: tuple[dict | None, str] | None = None) -> dict:
    """What :func:`sizing_args` asked for, read and checked: ``config`` (with the clock and
    bus overrides), ``dev`` (or None), ``family``, ``artifact``, ``activity`` and its
    description ``described``, ``dataflows``, ``shares`` and ``pes`` (the PE kinds).

    ``target`` is ``(dev, family)`` as :func:`sizing_device` read and checked them already
    (``explore`` does, before its other options); without it they are read here."""
    import dataclasses

    from ..errors import ConfigError
    from ..estimate import device
    from ..size import parse_pes, parse_shares, sizing_activity

    config, given = read_config(args.config)
    for field in ("clock_mhz", "external_bus_bits"):
        value = getattr(args, field)
        if value is not None:
            # The config field's own rule (ArrayConfig), not a second copy of it; the
            # refusal names the option that gave the value.
            try:
                array = dataclasses.replace(config.array, **{field: value})
            except ConfigError as err:
                option = "--" + field.replace("_", "-")
                raise InputError(f"{option} {value:g}: {one_line(err)}") from None
            config = dataclasses.replace(config, array=array)
    # Without a target, in the order size has always refused its inputs: the device among
    # the first, a --family it contradicts after the network and the activity.
    dev = (target[0] if target is not None else
           device(args.device) if args.device is not None else None)
    shares = parse_shares(args.neuron_share)
    pes = parse_pes(args.pe)
    artifact = design_artifact(args.artifact, config, args.config, given)
    act, described = sizing_activity(artifact, args.activity, args.spike_rate)
    if target is None:
        family, dev = sizing_family(args, dev), _usable(args, dev)
    else:
        family = target[1]
    return {"config": config, "dev": dev, "family": family,
            "artifact": artifact, "activity": act, "described": described,
            "dataflows": tuple(d.strip() for d in args.dataflow.split(",") if d.strip()),
            "shares": shares, "pes": pes}


def policy_replay_args(p: argparse.ArgumentParser) -> None:
    """The options of every command that replays recorded episodes through a policy."""
    p.add_argument("--policy", default=str(DEFAULT_POLICY), type=INPUT_FILE,
                   help="policy checkpoint (default: the shipped policy, compact.pt)")
    p.add_argument("--dataset", default=str(DEFAULT_DATASET), type=PATH,
                   help="LeRobot v2.1 dataset (default: the shipped sample recording)")
    p.add_argument("--config", default=str(DEFAULT_CONFIG),
                   help="YAML config or a shipped config's name (default: compact)")
    p.add_argument("--episodes", default=None, help="comma-separated episodes (default: all)")
    p.add_argument("--mapping", default=None, type=PATH,
                   help="dataset mapping YAML (default: picked from meta/info.json)")


def _zip_names(path: Path) -> list[str]:
    import zipfile

    if not zipfile.is_zipfile(path):
        return []
    with zipfile.ZipFile(path) as z:
        return z.namelist()


def is_run_result(path: Path) -> bool:
    """An ``.npz`` run result, what ``run`` writes."""
    return "actions_int.npy" in _zip_names(path)


def is_size_output(path: Path) -> bool:
    return (path / "size.json").is_file()


def save_npy(out: str, array: np.ndarray, force: bool, inputs=()) -> None:
    """Write ``array`` to ``out`` atomically; ``inputs`` are the paths the command read,
    which ``out`` must not be (:func:`spinal_hw.fsutil.atomic_file`)."""
    from ..fsutil import atomic_save, unprovable

    atomic_save(out, lambda f: np.save(f, array), owned=unprovable, force=force,
                what="an .npy array", inputs=inputs)


def config_file(name: str | None) -> Path | None:
    """The file ``--config`` names (a path, or a shipped config's name): an input that an
    output must not replace (``inputs`` of :mod:`spinal_hw.fsutil`)."""
    # '' names no file (read_config refuses it), not the working directory.
    return None if not name else config_path(name)


def design_artifact(artifact: str | None, config, config_name: str,
                    given: dict | None = None):
    """The artifact ``--artifact`` names, or the untrained seed-0 network of ``config``
    (read from ``config_name``, which a refusal of its network names).

    ``given``, the config's sections as its file gives them (``read_config``): beside an
    artifact, a network or numerics field it sets that differs from the artifact's is
    refused (:func:`check_beside_artifact`), for the artifact's are the ones modelled."""
    from quantize.artifact import load_artifact
    from quantize.flow import untrained_artifact

    from ..errors import ConfigError

    if artifact:
        loaded = load_artifact(artifact)
        if given is not None:
            check_beside_artifact(config_name, given, config, loaded, array=False)
        return loaded
    try:
        return untrained_artifact(config)
    except ConfigError as err:       # about the config (its network), not naming it
        raise ConfigError(f"{config_name}: {one_line(err)}") from None


def check_cache(cache: str, artifact: str | None) -> None:
    """Refuse an empty synthesis cache path ``--cache``, and one that is or lies inside the
    artifact directory the command reads, or any other artifact directory: its entries
    would be files the sealed manifest does not list, and every later command would refuse
    the artifact."""
    from quantize.artifact import is_artifact_dir

    from ..errors import OutputError
    from ..fsutil import resolve_path

    # An empty path is the working directory: its entries would be written there.
    if not cache:
        raise OutputError(f"--cache: expected a directory path, not {cache!r}")
    root = resolve_path(artifact) if artifact is not None else None
    path = resolve_path(cache)
    if path is None:
        return
    # Not only the artifact read: `estimate --cache art` without --artifact broke art too.
    for where in (path, *path.parents):
        if where == root or is_artifact_dir(where):
            name = artifact if where == root else where
            raise OutputError(f"--cache: {cache}: is or lies inside the artifact {name}, "
                              f"whose manifest lists every file: a cache entry there would "
                              f"make it unusable (give a directory outside it)")


def array_override(args: argparse.Namespace, artifact):
    """The artifact's array parameters, or the 'array' section of ``--config`` when given.

    A config without an 'array' section, or with a network or numerics field other than the
    artifact's, is refused (:func:`check_beside_artifact`): the first would replace the
    artifact's array by the defaults, the second would be ignored (the artifact is
    quantised), each without a word.
    """
    # Not a truthiness test: --config '' is refused by read_config, not the artifact's.
    if args.config is None:
        return artifact.config.array
    config, given = read_config(args.config)
    check_beside_artifact(args.config, given, config, artifact)
    return config.array


def check_beside_artifact(name: str, given: dict, config, artifact, *,
                          array: bool = True, sections: Sequence[str] = ("network", "numerics"),
                          role: str = "--config sets only the array") -> None:
    """Refuse the config ``name`` (read as ``config``, its sections as the file gives them
    ``given``: :func:`spinal_hw.config.read_config`) beside ``artifact`` when a field of
    ``sections`` (network and numerics) it sets differs from the artifact's, naming the
    field: the artifact is quantised, and the config's network and numerics would be
    ignored without a word. ``array``: refuse too a config without an 'array' section (the
    commands where it replaces the artifact's array, which it would reset to the defaults).
    ``role``: what --config does beside an artifact, which the refusal says."""
    path = config_path(name)
    if array and "array" not in given:
        raise InputError(f"{path}: no 'array' section, which is what --config sets for an "
                         "artifact (without one the artifact's array would be the defaults)")
    for section in sections:
        for key in given.get(section) or {}:
            mine = getattr(getattr(config, section), key)
            theirs = getattr(getattr(artifact.config, section), key)
            if mine != theirs:
                raise InputError(f"{path}: {section}.{key} is {mine!r}, but the artifact was "
                                 f"quantised with {theirs!r}; {role} "
                                 f"(quantise again for another {section})")


def episode_list(text: str | None, available: list[int], source: str) -> list[int]:
    if text is None:
        return list(available)
    try:
        episodes = [int(e) for e in text.split(",") if e.strip()]
    except ValueError:
        episodes = []
    # A list naming no episode (' ', ',') is no list of integers, not a missing episode.
    if not episodes:
        raise InputError(f"--episodes must be comma-separated integers, not {text!r}")
    bad = [e for e in episodes if e not in available]
    if bad:
        raise InputError(f"--episodes: episode {bad[0]} is not in {source} (it has "
                         f"episodes {available})")
    # An episode given twice would be replayed, counted and sampled twice.
    twice = _repeated(episodes)
    if twice is not None:
        raise InputError(f"--episodes: episode {twice} is given twice")
    return episodes


def shown(path) -> str:
    """``path`` relative to the working directory where under it (defaults are absolute)."""
    p = Path(path)
    try:
        return str(p.relative_to(Path.cwd())) if p.is_absolute() else str(p)
    except ValueError:
        return str(p)


def policy_dataset(args: argparse.Namespace, config):
    """The dataset of ``--dataset``/``--mapping``, its widths checked against ``config``."""
    from neurovla_host.mapping import PolicyDataset, check_dataset_dims

    dataset = PolicyDataset(args.dataset, args.mapping)
    check_dataset_dims(dataset, config, str(args.config))
    return dataset
