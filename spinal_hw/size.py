"""Array sizing for a latency budget: the design with the fewest estimated LUTs that meets it.

The search walks the array shapes the generator builds (:func:`candidate_arrays`): the
column counts, the dataflow (``broadcast``: one weight-memory read port; ``row_parallel``:
the weight memory banked into one read port per row, the rows being the time steps of the
window, ``docs/architecture.md``), where the weights live (on chip, or streamed through
the external weight port when they exceed the device's block RAM) and what the PEs do
(``array.pe``: multiply, a DSP each where the family has them, or add one bit-plane of the
operand per cycle, no DSP, the multi-bit layers' accumulation that many times longer). For
each it computes

- the cycles of one inference by the cycle model (:mod:`spinal_hw.cycle_model`, which the
  tests hold equal to the RTL) at the given activity: worst case (every input active and
  non-zero at every step, every neuron spiking) by default, an independent per-step spike
  rate, or the golden model's activity on a latents file (its slowest vector);
- LUT, FF, BRAM and DSP by the analytic model (:mod:`spinal_hw.resources`) of the device's
  family;
- the energy per inference (:mod:`spinal_hw.energy`) at that activity.

Among the shapes that meet the budget and fit the device it returns the one with the fewest
LUTs. When none does it names the binding constraint and by how much: *memory bandwidth*
(issuing the weight rows alone exceeds the budget), *compute* (the neuron and write-back
pipeline of one tile per layer already exceeds it) or *device capacity* (the designs fast
enough do not fit; the resources and the overshoot of the one nearest to fitting, the
least over on its worst resource, which is not the one of fewest LUTs where DSPs or block
RAM bind).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from quantize.golden import Activity

from .config import DATAFLOWS, NEURON_SHARES, PE_KINDS, WEIGHT_PLACEMENTS, ArrayConfig, Config
from .cycle_model import expected_counters, issue_cycles
from .energy import energy_per_inference
from .errors import InputError, SizingError
from .fsutil import atomic_file
from .params import HardwareParams

__all__ = ["BRAM_BITS", "NEURON_SHARES", "PE_KINDS", "WEIGHT_PLACEMENTS", "SizingError",
           "activity", "candidate_arrays", "candidate_columns", "confirm_by_synthesis",
           "evaluate", "over_device", "pareto_front", "parse_pes", "parse_shares", "search",
           "search_fastest", "sizing_activity", "usable_device"]

#: Bits of one block RAM of each family's ``bram`` unit (configs/devices.yaml).
BRAM_BITS = {"xilinx7": 36 * 1024, "ecp5": 18 * 1024, "ice40": 4 * 1024}


def activity(artifact, mode: str, spike_rate: float | None = None,
             latents: np.ndarray | None = None) -> Activity:
    """The activity the counters are computed from: ``mode`` is ``"worst"``, ``"rate"``
    (``spike_rate`` per neuron and step, independent) or ``"golden"`` (the golden model on
    ``latents``); see :class:`~quantize.golden.Activity`."""
    if mode == "golden":
        return Activity.from_latents(artifact, latents)
    if mode == "worst":
        return Activity.worst(artifact)
    if mode == "rate":
        return Activity.at_rate(artifact, spike_rate)
    raise InputError(f"unknown activity mode {mode!r}")


def sizing_activity(artifact, latents_file: str | None = None,
                    spike_rate: float | None = None) -> tuple[Activity, str]:
    """The activity of ``size`` and ``explore`` and its description: the golden model on the
    latents of ``latents_file`` (its slowest vector), an independent ``spike_rate``, or the
    worst case."""
    if latents_file:
        from quantize.quantizer import load_latents

        latents = load_latents(latents_file, artifact.layers[0].n_in,
                               artifact.config.network.timesteps)
        return (activity(artifact, "golden", latents=latents),
                f"golden model on {latents_file} (slowest vector)")
    if spike_rate is not None:
        return (activity(artifact, "rate", spike_rate=spike_rate),
                f"spike rate {spike_rate:g} per neuron and step")
    return activity(artifact, "worst"), "worst case (every input active, every neuron spiking)"


def parse_shares(text: str) -> tuple[int, ...]:
    """``--neuron-share``'s comma-separated list of columns per neuron unit."""
    try:
        shares = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        shares = ()
    if not shares or min(shares) < 1:
        raise InputError(f"--neuron-share must list integers >= 1, comma-separated, not "
                         f"{text!r}")
    return tuple(sorted(set(shares)))


def parse_pes(text: str) -> tuple[str, ...]:
    """``--pe``'s comma-separated list of PE kinds (:data:`PE_KINDS`), in that order."""
    pes = [v.strip() for v in text.split(",") if v.strip()]
    bad = [v for v in pes if v not in PE_KINDS]
    if bad or not pes:
        raise InputError(f"--pe must list some of {', '.join(PE_KINDS)}, comma-separated, "
                         f"not {text!r}")
    return tuple(k for k in PE_KINDS if k in pes)


def _shape(p: dict[str, Any]) -> str:
    """A point's array in words, for the messages."""
    return (f"{p['columns']} columns, {p['neuron_share']} per neuron unit, {p['dataflow']}, "
            f"{p['pe']} PEs, weights {p['weights']}")


def candidate_columns(artifact, limit: int | None = None) -> list[int]:
    """Column counts worth trying: every count that changes some layer's tiling.

    Beyond the widest layer more columns only add PEs; between two counts with the same
    tiles per layer the smaller has fewer LUTs and no more cycles, so only the smallest
    count of each tiling is kept.
    """
    widest = max(q.n_out for q in artifact.layers)
    top = min(widest, limit or widest)
    seen, out = set(), []
    for c in range(1, top + 1):
        tiling = tuple(-(-q.n_out // c) for q in artifact.layers)
        if tiling not in seen:
            seen.add(tiling)
            out.append(c)
    return out


def evaluate(hw: HardwareParams, act: Activity, family: str,
             calibration: dict[str, Any] | None = None) -> dict[str, Any]:
    """Cycles (slowest vector), latency, resources and energy of one design point."""
    return _evaluate(hw, act, family, calibration)[0]


def _evaluate(hw: HardwareParams, act: Activity, family: str,
              calibration: dict[str, Any] | None) -> tuple[dict[str, Any], np.ndarray]:
    """:func:`evaluate`'s point and the cycles of every vector."""
    from . import resources

    counters = expected_counters(hw, act)
    cycles = int(np.max(counters["cycles"]))
    model = resources.predict(hw, family, calibration)
    res = model["total"]
    e = energy_per_inference(hw, counters, family)
    point = {"columns": hw.array.columns, "rows": hw.rows, "pes": hw.rows * hw.array.columns,
             "neuron_share": hw.array.neuron_share, "dataflow": hw.array.dataflow,
             "pe": hw.array.pe, "weights": hw.weight_store,
             "cycles": cycles, "latency_ms": cycles / (hw.array.clock_mhz * 1e3),
             **{k: res[k] for k in ("lut", "ff", "bram", "dsp")},
             "energy_uj": e["energy_uj"], "weight_bits": hw.weight_bits_total,
             "array": dataclasses.asdict(hw.array),
             "model_caveats": model["model"]["caveats"]}
    return point, np.asarray(counters["cycles"])


def _weight_capacity_bits(dev: dict[str, Any], family: str) -> int:
    return dev["bram"] * BRAM_BITS[family]


#: The resources ``--utilisation`` cuts: the logic a placer must fit and a router must reach
#: (block RAM and DSPs are sites of their own, which a design may fill).
UTILISED = ("lut", "ff")


def usable_device(dev: dict[str, Any], utilisation: float) -> dict[str, Any]:
    """``dev`` as a design may fill it: its LUTs and FFs (:data:`UTILISED`) cut to the share
    ``utilisation`` (in ``(0, 1]``; rounded down), the rest left to place and route, its
    block RAM and DSPs whole. The cut device's ``name`` says so, ``utilisation`` is that
    share and ``capacity`` the device's own counts; at 1 it is ``dev`` itself."""
    if isinstance(utilisation, bool) or not isinstance(utilisation, (int, float)) or \
            not 0 < utilisation <= 1:
        raise InputError(f"--utilisation must be a share of the device in (0, 1], "
                         f"not {utilisation!r}")
    if utilisation == 1:
        return dev
    return {**dev, **{k: math.floor(dev[k] * utilisation) for k in UTILISED},
            "name": f"{dev['name']} at {utilisation:.0%} of its LUTs and FFs",
            "utilisation": utilisation, "capacity": {k: dev[k] for k in UTILISED}}


def over_device(point: dict[str, Any], dev: dict[str, Any] | None, family: str
                ) -> dict[str, dict[str, float]]:
    """Resources of ``point`` over the device's capacity (empty when it fits)."""
    if dev is None:
        return {}
    over = {k: {"needed": point[k], "available": dev[k]}
            for k in ("lut", "ff", "bram", "dsp") if point[k] > dev[k]}
    bits = _weight_capacity_bits(dev, family)
    if point["weights"] == "on-chip" and point["weight_bits"] > bits:
        over["weight_memory_bits"] = {"needed": point["weight_bits"], "available": bits}
    return over


def candidate_arrays(artifact, array: ArrayConfig, dataflows: tuple[str, ...],
                     weights: str, dev: dict[str, Any] | None, family: str,
                     max_columns: int | None = None,
                     neuron_shares: tuple[int, ...] = (1,),
                     pes: tuple[str, ...] | None = None) -> list[ArrayConfig]:
    """The array shapes of the search: every :func:`candidate_columns` count for each of
    ``dataflows``, with the weights on chip, through the external port, or (``"auto"``)
    on chip unless they exceed the device's block RAM, for each of ``neuron_shares``
    (columns per neuron unit) the counts rounded up to its multiples, and each of ``pes``
    (PE kinds, :data:`PE_KINDS`; default ``array``'s).

    The external port keeps ``array``'s bus width and latency; it serves the broadcast
    dataflow only (the row-parallel one would need one port per row), so row-parallel
    shapes keep their weights on chip.
    """
    if weights not in WEIGHT_PLACEMENTS:
        raise InputError(f"--weights must be one of {', '.join(WEIGHT_PLACEMENTS)}, "
                         f"not {weights!r}")
    # A dataflow listed twice is one search axis value (as parse_pes and parse_shares keep
    # one of each): its shapes were evaluated, listed and drawn twice.
    dataflows = tuple(dict.fromkeys(dataflows))
    bad = [d for d in dataflows if d not in DATAFLOWS]
    if bad or not dataflows:
        raise InputError(f"--dataflow must list some of {', '.join(DATAFLOWS)}, not "
                         f"{','.join(dataflows)!r}")
    pes = (array.pe,) if pes is None else tuple(pes)
    if not pes or any(k not in PE_KINDS for k in pes):
        raise InputError(f"--pe must list some of {', '.join(PE_KINDS)}, comma-separated, "
                         f"not {','.join(pes)!r}")
    if weights == "external" and "broadcast" not in dataflows:
        raise InputError("--weights external needs the broadcast dataflow (the external port "
                         "serves one weight row at a time)")
    if weights == "auto" and dev is not None:
        # All weights go external once they exceed the device's block RAM.
        budget = _weight_capacity_bits(dev, family) / 1024
    else:
        budget = {"on-chip": None, "auto": None, "external": 0}[weights]
    out = []
    for dataflow in dataflows:
        if dataflow == "row_parallel" and weights == "external":
            continue
        dataflow_budget = None if dataflow == "row_parallel" else budget
        for share in neuron_shares:
            counts = sorted({-(-c // share) * share
                             for c in candidate_columns(artifact, max_columns)})
            out += [dataclasses.replace(array, columns=c, dataflow=dataflow,
                                        weight_budget_kbit=dataflow_budget, neuron_share=share,
                                        pe=pe)
                    for pe in pes for c in counts if max_columns is None or c <= max_columns]
    if not out:
        # Every count rounded up to a share's multiple lies past --max-columns: the sweep
        # would be empty (the search took the quickest of no points: a ValueError).
        raise InputError(f"--max-columns {max_columns}: no array shape to search, as every "
                         f"--neuron-share ({','.join(map(str, neuron_shares))}) rounds the "
                         f"column count up past it (give --max-columns >= "
                         f"{min(neuron_shares)} or a smaller --neuron-share)")
    return out


def _limit(hw: HardwareParams, act: Activity, cycles: np.ndarray) -> dict[str, Any]:
    """Where the cycles of design ``arr`` go on its slowest vector: issuing weight rows
    (memory bandwidth: one row per read port and cycle, or a row every ``beats_per_row``
    cycles through the external port; bit-serial PEs hold each row for its layer's planes,
    on chip, and through the port take a row every ``max(beats_per_row, planes)`` cycles)
    and everything else (the compute pipeline).

    Called on the fastest searched design, this is what the search can offer at best and
    why: the widest array is not always the fastest (through the external port a row of
    the widest array takes as many beats for a 7-output layer as for a 1536-output one).
    """
    k = int(np.argmax(cycles))
    rows = 0
    for layer in hw.layers:
        issue = issue_cycles(hw, layer, int(act.active_inputs[k, layer.index]),
                             act.nonzero_inputs[k, layer.index])
        if hw.external_weights:
            issue *= max(hw.beats_per_row, hw.planes(layer))
        else:
            issue *= hw.planes(layer)
        rows += issue * layer.tiles
    total = int(cycles[k])
    return {"cycles": total, "weight_rows": rows, "pipeline": total - rows,
            "columns": hw.array.columns, "neuron_share": hw.array.neuron_share,
            "dataflow": hw.array.dataflow, "pe": hw.array.pe, "weights": hw.weight_store}


def search(artifact, config: Config, budget_ms: float, family: str,
           dev: dict[str, Any] | None, act: Activity,
           max_columns: int | None = None, dataflows: tuple[str, ...] = DATAFLOWS,
           weights: str = "auto", neuron_shares: tuple[int, ...] = NEURON_SHARES,
           pes: tuple[str, ...] = PE_KINDS) -> dict[str, Any]:
    """Sweep :func:`candidate_arrays` (for each PE kind of ``pes``); the passing design with
    the fewest LUTs.

    Returns ``{"chosen", "points", "fastest"}`` (plain data); raises :class:`SizingError`
    naming the binding constraint when nothing passes.
    """
    if not 0 < budget_ms < math.inf:
        # inf would also be written to size.json as Infinity, which JSON readers refuse.
        raise InputError(f"--latency-budget-ms must be a finite number > 0, not {budget_ms!r}")
    points, fastest = _sweep(artifact, config, family, dev, act, max_columns, dataflows,
                             weights, neuron_shares, pes)
    clock_khz = config.array.clock_mhz * 1e3
    for p in points:
        p["meets_budget"] = p["latency_ms"] <= budget_ms
        p["passes"] = p["meets_budget"] and not p["over_device"]
    passing = [p for p in points if p["passes"]]
    if passing:
        chosen = min(passing, key=lambda p: (p["lut"], p["latency_ms"]))
        return {"chosen": chosen, "points": points, "fastest": fastest}
    fast = [p for p in points if p["meets_budget"]]
    if not fast:
        budget_cycles = budget_ms * clock_khz
        shape = _shape(fastest)
        if fastest["weight_rows"] > budget_cycles:
            what = (f"memory bandwidth: the fastest searched design ({shape}) spends "
                    f"{fastest['weight_rows']} of its {fastest['cycles']} cycles issuing weight "
                    f"rows, {fastest['weight_rows'] / clock_khz:.4g} ms alone")
        else:
            what = (f"compute: the fastest searched design ({shape}) takes "
                    f"{fastest['cycles']} cycles, {fastest['weight_rows']} of them issuing "
                    "weight rows")
        # A ratio past 100 as a percentage was hundreds of digits for a budget of 1e-300 ms.
        ratio = fastest["latency_ms"] / budget_ms
        excess = (f"{ratio - 1:.1%} over the budget" if ratio < 100 else
                  f"{ratio:.3g} times the budget")
        raise SizingError(f"no array meets {budget_ms:g} ms at {config.array.clock_mhz:g} MHz; "
                          f"{what}; it needs {fastest['latency_ms']:.4g} ms, {excess}")
    near = min(fast, key=_nearness)
    raise SizingError(f"device capacity: no design meeting {budget_ms:g} ms fits "
                      f"{dev['name']}; the nearest to fitting ({NEAREST}) is "
                      f"{_shape(near)}: it needs {_overshoot(near['over_device'])}")


def _sweep(artifact, config: Config, family: str, dev: dict[str, Any] | None, act: Activity,
           max_columns: int | None, dataflows: tuple[str, ...], weights: str,
           neuron_shares: tuple[int, ...], pes: tuple[str, ...]
           ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every candidate array evaluated (with its ``over_device``), and where the cycles of
    the fastest of them go (:func:`_limit`)."""
    from . import resources

    calibration = resources.load_calibration()
    arrays = candidate_arrays(artifact, config.array, tuple(dataflows), weights, dev, family,
                              max_columns, tuple(neuron_shares), tuple(pes))
    points, runs = [], []
    for arr in arrays:
        hw = HardwareParams.from_artifact(artifact, arr)
        p, cycles = _evaluate(hw, act, family, calibration)
        p["over_device"] = over_device(p, dev, family)
        points.append(p)
        runs.append((hw, cycles))
    quickest = min(range(len(points)), key=lambda i: (points[i]["latency_ms"],
                                                      points[i]["lut"]))
    hw, cycles = runs[quickest]
    fastest = _limit(hw, act, cycles)
    fastest["latency_ms"] = fastest["cycles"] / (config.array.clock_mhz * 1e3)
    return points, fastest


#: How :func:`_nearness` ranks the designs that do not fit, in the messages' words.
NEAREST = "the least overshoot on its worst resource"


def _whole(needed: float) -> int:
    """A modelled count of LUTs, FFs, block RAMs or DSPs as the device must hold it: whole,
    rounded up (so it is over a device's count exactly when the model's figure is)."""
    return math.ceil(needed)


def _ratio(resource: str, v: dict[str, float]) -> float:
    needed = v["needed"] if resource == "weight_memory_bits" else _whole(v["needed"])
    return needed / v["available"]


def _nearness(p: dict[str, Any]) -> tuple:
    """The sort key of the designs that do not fit, nearest to fitting first: the ratio of
    need to capacity of its worst resource (in whole units), then how many resources are
    over, then LUTs and latency. The design of fewest LUTs is not the nearest where DSPs or
    block RAM bind: a bit-serial array takes fewer DSPs and more LUTs."""
    over = p["over_device"]
    return (max(_ratio(k, v) for k, v in over.items()), len(over), p["lut"], p["latency_ms"])


def _overshoot(over: dict[str, dict[str, float]]) -> str:
    """Each resource over, as the device must hold it: ``dsp 9 > 8 (model 8.3, +12%)``
    (a count rounded up, the model's figure beside it for the resources counted in few
    units, block RAM and DSPs, where the fraction matters; the percentage of the whole
    count)."""
    parts = []
    for k, v in over.items():
        if k == "weight_memory_bits":
            parts.append(f"{k} {v['needed']:g} > {v['available']:g} "
                         f"({_ratio(k, v) - 1:+.0%})")
            continue
        need = _whole(v["needed"])
        model = (f"model {v['needed']:g}, " if k in ("bram", "dsp") and need != v["needed"]
                 else "")
        parts.append(f"{k} {need} > {v['available']:g} ({model}{_ratio(k, v) - 1:+.0%})")
    return ", ".join(parts)


def search_fastest(artifact, config: Config, family: str, dev: dict[str, Any] | None,
                   act: Activity, max_columns: int | None = None,
                   dataflows: tuple[str, ...] = DATAFLOWS, weights: str = "auto",
                   neuron_shares: tuple[int, ...] = NEURON_SHARES,
                   pes: tuple[str, ...] = PE_KINDS) -> dict[str, Any]:
    """The fastest design of :func:`candidate_arrays` (for each PE kind of ``pes``) that fits
    ``dev`` (fewest LUTs among equals), and what stops a faster one: the device's capacity
    (the faster design nearest to fitting, :func:`_nearness`, and its overshoot), or nothing
    in the device when no searched design is faster (with where its cycles go: issuing
    weight rows, or the compute pipeline).

    Returns ``{"chosen", "points", "fastest", "binding"}`` (``passes``: fits the device);
    raises :class:`SizingError` when no design fits (naming the one nearest to fitting).
    """
    if dev is None:
        raise InputError("--fastest needs --device (the design must fit something)")
    points, fastest = _sweep(artifact, config, family, dev, act, max_columns, dataflows,
                             weights, neuron_shares, pes)
    for p in points:
        p["passes"] = not p["over_device"]
    fits = [p for p in points if p["passes"]]
    if not fits:
        near = min(points, key=_nearness)
        raise SizingError(f"device capacity: no design fits {dev['name']}; the nearest to "
                          f"fitting ({NEAREST}) is {_shape(near)}: it needs "
                          f"{_overshoot(near['over_device'])}")
    chosen = min(fits, key=lambda p: (p["latency_ms"], p["lut"]))
    faster = [p for p in points if p["latency_ms"] < chosen["latency_ms"]]
    if faster:
        near = min(faster, key=_nearness)
        binding = {"constraint": "device capacity",
                   "next_faster": {k: near[k] for k in ("columns", "neuron_share", "dataflow",
                                                        "pe", "weights", "latency_ms",
                                                        "model_caveats")},
                   "over_device": near["over_device"],
                   "text": f"device capacity: the faster design nearest to fitting "
                           f"({NEAREST}: {_shape(near)}, {near['latency_ms']:.4g} ms) needs "
                           f"{_overshoot(near['over_device'])} on {dev['name']}"}
    else:
        binding = {"constraint": "none in the device",
                   "text": f"no searched design is faster ({fastest['weight_rows']} of its "
                           f"{fastest['cycles']} cycles issue weight rows)"}
    return {"chosen": chosen, "points": points, "fastest": fastest, "binding": binding}


def pareto_front(points: list[dict[str, Any]]) -> list[int]:
    """Indices of the passing points (``passes``: within the budget and the device) that no
    other passing point beats on both LUTs and latency, fewest LUTs first (the first is
    :func:`search`'s choice)."""
    passing = [i for i, p in enumerate(points) if p.get("passes")]
    front = [i for i in passing
             if not any((points[j]["lut"] <= points[i]["lut"]
                         and points[j]["latency_ms"] <= points[i]["latency_ms"])
                        and (points[j]["lut"], points[j]["latency_ms"])
                        != (points[i]["lut"], points[i]["latency_ms"]) for j in passing)]
    return sorted(front, key=lambda i: (points[i]["lut"], points[i]["latency_ms"]))


#: The resources whose model error ``explore`` reports.
COMPARED = ("lut", "ff", "bram", "dsp")


def confirm_by_synthesis(artifact, points: list[dict[str, Any]], families, cache_dir,
                         pool=None, progress: bool = False,
                         calibration: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Synthesise the designs of ``points`` on each of ``families`` (on ``pool``,
    :func:`spinal_hw.estimate.synthesise_designs`) and compare the analytic model.

    Returns
    -------
    list of dict
        Per point: ``columns``, ``dataflow``, ``pe``, ``weights``, ``array``, ``neuron_share``
        (columns per neuron unit) and ``families``:
        family -> ``synthesis`` and ``model`` (``lut``, ``ff``, ``bram``, ``dsp``),
        ``relative_error`` ((model - synthesis) / synthesis, the synthesis floored at 1),
        ``tool``, ``seconds``, ``cached``.
    """
    from . import resources
    from .estimate import synthesise_designs

    calibration = calibration or resources.load_calibration()
    hws = [HardwareParams.from_artifact(artifact, ArrayConfig(**p["array"])) for p in points]
    names = [f"{p['columns']} columns/{p['array'].get('neuron_share', 1)} per unit "
             f"{p['dataflow']} {p['array'].get('pe', 'multiply')} weights {p['weights']}"
             for p in points]
    synth = synthesise_designs(hws, families, cache_dir, pool, names=names, progress=progress)
    out = []
    for p, hw, per_family in zip(points, hws, synth, strict=True):
        entry = {k: p[k] for k in ("columns", "dataflow", "weights", "array")}
        entry["pe"] = p["array"].get("pe", "multiply")
        entry["neuron_share"] = p["array"].get("neuron_share", 1)
        entry["families"] = {}
        for fam, res in per_family.items():
            model = resources.predict(hw, fam, calibration)["total"]
            got = {r: res["total"][r] for r in COMPARED}
            entry["families"][fam] = {
                "synthesis": got, "model": {r: model[r] for r in COMPARED},
                "relative_error": {r: round((model[r] - got[r]) / max(got[r], 1), 4)
                                   for r in COMPARED},
                "tool": res["tool"], "seconds": res["seconds"], "cached": res["cached"],
                "entry": res["entry"]}
        out.append(entry)
    return out


def plot_pareto(points: list[dict[str, Any]], chosen: dict[str, Any] | None, path: Path,
                title: str, synthesised: list[dict[str, Any]] | None = None,
                family: str | None = None) -> None:
    """Latency vs LUTs, colour = energy per inference (rendering only); with
    ``synthesised`` (:func:`confirm_by_synthesis`), each synthesised point is ringed and its
    synthesised LUTs on ``family`` drawn as a cross, labelled with the model's error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    energies = [p["energy_uj"] for p in points]
    norm = matplotlib.colors.Normalize(min(energies), max(energies))
    markers = {("broadcast", "on-chip"): "o", ("row_parallel", "on-chip"): "s",
               ("broadcast", "external"): "^"}
    # Legend entries are grey proxies: the markers' own colours are energies.
    handles = []
    sc = None
    for (dataflow, weights), marker in markers.items():
        group = [p for p in points if (p["dataflow"], p["weights"]) == (dataflow, weights)]
        if group:
            sc = ax.scatter([p["lut"] for p in group], [p["latency_ms"] for p in group],
                            c=[p["energy_uj"] for p in group], cmap="viridis", norm=norm,
                            s=28, marker=marker)
            handles.append(Line2D([], [], color="grey", marker=marker, linestyle="",
                                  label=f"{dataflow}, weights {weights}"))
    if chosen is not None:
        ax.scatter([chosen["lut"]], [chosen["latency_ms"]], s=140, facecolors="none",
                   edgecolors="red")
        handles.append(Line2D([], [], marker="o", markersize=11, markerfacecolor="none",
                              markeredgecolor="red", linestyle="",
                              label=f"chosen: {chosen['columns']} columns, "
                                    f"{chosen['dataflow']}"))
    for k, entry in enumerate(synthesised or ()):
        point = next(p for p in points if p["array"] == entry["array"])
        ax.scatter([point["lut"]], [point["latency_ms"]], s=80, facecolors="none",
                   edgecolors="black", linewidths=0.8)
        fam = entry["families"].get(family) if family else None
        if fam is not None:
            lut = fam["synthesis"]["lut"]
            ax.scatter([lut], [point["latency_ms"]], marker="x", color="black", s=36)
            ax.annotate(f"{fam['relative_error']['lut']:+.0%}", (lut, point["latency_ms"]),
                        textcoords="offset points", xytext=(4, 4), fontsize=7)
        if k == 0:
            handles.append(Line2D([], [], marker="o", markersize=8, markerfacecolor="none",
                                  markeredgecolor="black", linestyle="",
                                  label="synthesised (model)"))
            if fam is not None:
                handles.append(Line2D([], [], marker="x", color="black", linestyle="",
                                      label=f"synthesised LUTs ({family}), model error"))
    ax.legend(handles=handles, fontsize=8)
    fig.colorbar(sc, ax=ax, label="energy per inference (uJ)")
    ax.set_xlabel("LUTs (analytic model)")
    ax.set_ylabel("latency (ms)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    try:
        atomic_file(path, lambda tmp: fig.savefig(tmp, dpi=120))
    finally:
        plt.close(fig)
