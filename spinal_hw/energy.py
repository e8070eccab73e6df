"""Energy per inference from the accelerator's event counters.

``E = static_mw x latency + sum over events of count x energy per event``, with the
coefficients of one device family read from ``configs/energy/<family>.yaml`` (each with its
source). The events and where their counts come from:

=================  ==========================================================  ==========
event              count per inference                                         source
=================  ==========================================================  ==========
``static``         ``cycles / clock`` (latency) x ``static_mw``                counter
``clock``          ``cycles`` x (PEs x ``clock_pj_per_pe_cycle``               counter
                   + ``control_pj_per_cycle``)
``accumulate``     ``accumulates`` (non-zero operand x neuron) x               counter
                   ``accumulate_pj``; bit-serial (``array.pe: bit_serial``):
                   x the layer's bit-planes, at ``serial_add_pj``
``weight_read``    ``weight_reads`` x columns x weight bits (at                counter
                   ``external_read_pj_per_bit`` through the external port)
``neuron_update``  tiles x columns x T per layer (every unit steps every row)  structure
``writeback``      neurons per layer (one buffer word or action each)          structure
``spike``          ``spike_counts`` summed over layers and steps               counter
``io``             ``T x d_in`` input words + ``T x d_out`` action words       structure
=================  ==========================================================  ==========

A multiplying PE multiplies and adds once per accumulate (``accumulate_pj``). A bit-serial
PE only adds, once per bit-plane cycle of a non-zero operand (the counter counts every such
cycle): ``serial_add_pj`` each, an upper bound, since on a clear bit the PE holds its
accumulator instead. The feed's shift and negate of each column's weight by the plane is
left out (the coefficient files say why). Both PEs clock the same ``acc_bits`` accumulator
and nothing else, so ``clock_pj_per_pe_cycle`` serves both; a bit-serial design's extra
cycles pay it through ``cycles``.

The counters are the RTL's (``sim.backends`` returns them per inference); the golden model
predicts them exactly (:func:`spinal_hw.cycle_model.expected_counters`, held equal by the
tests), so the same call serves a co-simulation, ``verify`` and ``estimate``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from quantize.backends import ENERGY_COUNTERS
from quantize.golden import Activity

from .config import read_yaml
from .errors import ConfigError, InputError
from .params import HardwareParams
from .paths import ENERGY_DIR

__all__ = ["COEFFICIENT_DIR", "EVENTS", "energy_per_family", "energy_per_inference",
           "load_coefficients"]

COEFFICIENT_DIR = ENERGY_DIR

#: Event coefficients every family file must give (pJ per event or per bit / cycle).
EVENTS = ("accumulate_pj", "serial_add_pj", "weight_read_pj_per_bit",
          "external_read_pj_per_bit", "neuron_update_pj", "writeback_pj", "spike_pj",
          "io_word_pj", "clock_pj_per_pe_cycle", "control_pj_per_cycle")

#: Counters :func:`energy_per_inference` reads (marked so in the one counter table).
COUNTERS = ENERGY_COUNTERS


def _value(path: Path, where: str, entry: Any) -> float:
    if not isinstance(entry, dict) or set(entry) != {"value", "source"}:
        raise ConfigError(f"{path}: '{where}' must be a mapping with exactly 'value' and "
                          "'source'")
    value, source = entry["value"], entry["source"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        raise ConfigError(f"{path}: '{where}.value' must be a number >= 0, not {value!r}")
    if not isinstance(source, str) or not source.strip():
        raise ConfigError(f"{path}: '{where}.source' must name where the value comes from")
    return float(value)


def load_coefficients(family: str, path: str | Path | None = None) -> dict[str, Any]:
    """Coefficients of ``family`` (``configs/energy/<family>.yaml`` unless ``path``).

    Returns ``{"family", "file", "static_mw", "events": {name: value}}``; a missing file,
    key or source, an unknown key or a negative value is a one-line :class:`ConfigError`.
    """
    path = Path(path) if path is not None else COEFFICIENT_DIR / f"{family}.yaml"
    if path is None or not path.is_file():
        known = sorted(p.stem for p in COEFFICIENT_DIR.glob("*.yaml"))
        raise ConfigError(f"{path}: no energy coefficients for family {family!r} "
                          f"(known: {', '.join(known)})")
    data = read_yaml(path, "energy coefficients")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    extra = sorted(set(data) - {"family", "process", "static_mw", "events"})
    if extra:
        raise ConfigError(f"{path}: unknown key {extra[0]!r}")
    for key in ("family", "static_mw", "events"):
        if key not in data:
            raise ConfigError(f"{path}: missing key {key!r}")
    if data["family"] != family:
        raise ConfigError(f"{path}: 'family' is {data['family']!r}, expected {family!r}")
    events = data["events"]
    if not isinstance(events, dict):
        raise ConfigError(f"{path}: 'events' must be a mapping")
    unknown = sorted(set(events) - set(EVENTS))
    if unknown:
        raise ConfigError(f"{path}: unknown event 'events.{unknown[0]}' (expected "
                          f"{', '.join(EVENTS)})")
    missing = [e for e in EVENTS if e not in events]
    if missing:
        raise ConfigError(f"{path}: missing event 'events.{missing[0]}'")
    return {"family": family, "file": str(path),
            "static_mw": _value(path, "static_mw", data["static_mw"]),
            "events": {e: _value(path, f"events.{e}", events[e]) for e in EVENTS}}


def _per_inference(counters: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    for key in COUNTERS:
        if key not in counters:
            raise InputError(f"counters: missing counter {key!r} (expected {COUNTERS})")
    cycles = np.asarray(counters["cycles"], dtype=np.float64).reshape(-1)
    out = {"cycles": cycles}
    for key in ("weight_reads", "accumulates"):
        value = np.asarray(counters[key], dtype=np.float64).reshape(-1)
        if value.shape != cycles.shape:
            raise InputError(f"counters: {key!r} has {value.size} inferences, 'cycles' "
                             f"{cycles.size}")
        out[key] = value
    spikes = np.asarray(counters["spike_counts"], dtype=np.float64)
    if spikes.ndim == 0 or spikes.shape[0] != cycles.size:
        raise InputError(f"counters: 'spike_counts' must be [inferences, ...] with "
                         f"{cycles.size} inferences, not shape {list(spikes.shape)}")
    out["spikes"] = spikes.reshape(cycles.size, -1).sum(axis=1)
    return out


def energy_per_inference(hw: HardwareParams, counters: dict[str, np.ndarray] | Activity,
                         family: str = "xilinx7", coefficients: str | Path | None = None
                         ) -> dict[str, Any]:
    """Mean energy of one inference and its breakdown by event, from the event counters
    (or an activity, whose counters the cycle model predicts).

    Parameters
    ----------
    hw : HardwareParams
        The design (``HardwareParams.from_artifact(artifact, array)``); its clock is
        ``hw.array.clock_mhz``, its ``array.pe`` picks the accumulate coefficient
        (``accumulate_pj``, or ``serial_add_pj`` for ``bit_serial``).
    counters : dict of str to ndarray
        Per-inference counters as the RTL backends return them (``RTLRun.counters``) or
        :func:`spinal_hw.cycle_model.expected_counters` predicts them: ``cycles [N]``,
        ``weight_reads [N]``, ``accumulates [N]``, ``spike_counts [N, layers, T]``; other
        keys are ignored. Or an :class:`~quantize.golden.Activity` (the golden model's, the
        worst case, a spike rate): its counters by
        :func:`~spinal_hw.cycle_model.expected_counters`.
    family : str
        ``xilinx7``, ``ecp5`` or ``ice40`` (a file in ``configs/energy/``).
    coefficients : path, optional
        Another coefficient file for ``family``.

    Returns
    -------
    dict
        JSON-able: ``family``, ``coefficients`` (file), ``clock_mhz``, ``inferences``,
        ``latency_us`` (mean), ``energy_uj`` (mean total), ``energy_uj_min`` /
        ``energy_uj_max``, ``power_mw`` (mean energy over mean latency), ``breakdown_uj``
        (mean per event: static, clock, accumulate, weight_read, neuron_update, writeback,
        spike, io; they sum to ``energy_uj``) and ``events`` (mean count per event).
    """
    coef = load_coefficients(family, coefficients)
    ev = coef["events"]
    if isinstance(counters, Activity):
        # Imported here: the cycle model imports the Amaranth components it times, which
        # counters alone never need.
        from .cycle_model import expected_counters

        counters = expected_counters(hw, counters)
    c = _per_inference(counters)
    T, C = hw.rows, hw.array.columns
    latency_s = c["cycles"] / (hw.array.clock_mhz * 1e6)
    neuron_updates = sum(layer.tiles * C * T for layer in hw.layers)
    writebacks = sum(layer.n_out for layer in hw.layers)
    io_words = T * (hw.layers[0].n_in + hw.layers[-1].n_out)
    pj = {
        "static": coef["static_mw"] * 1e-3 * latency_s * 1e12,
        "clock": c["cycles"] * (T * C * ev["clock_pj_per_pe_cycle"]
                                + ev["control_pj_per_cycle"]),
        "accumulate": c["accumulates"]
        * ev["serial_add_pj" if hw.bit_serial else "accumulate_pj"],
        "weight_read": c["weight_reads"] * C * hw.num.weight_bits
        * ev["external_read_pj_per_bit" if hw.external_weights else "weight_read_pj_per_bit"],
        "neuron_update": np.full_like(c["cycles"], neuron_updates * ev["neuron_update_pj"]),
        "writeback": np.full_like(c["cycles"], writebacks * ev["writeback_pj"]),
        "spike": c["spikes"] * ev["spike_pj"],
        "io": np.full_like(c["cycles"], io_words * ev["io_word_pj"]),
    }
    total = sum(pj.values())
    mean_latency = float(latency_s.mean())
    mean_uj = float(total.mean()) * 1e-6
    return {
        "family": family, "coefficients": coef["file"], "clock_mhz": hw.array.clock_mhz,
        "inferences": int(c["cycles"].size),
        "weights": hw.weight_store,
        "latency_us": mean_latency * 1e6,
        "energy_uj": mean_uj,
        "energy_uj_min": float(total.min()) * 1e-6, "energy_uj_max": float(total.max()) * 1e-6,
        "power_mw": mean_uj * 1e-6 / mean_latency * 1e3 if mean_latency else 0.0,
        "breakdown_uj": {k: float(v.mean()) * 1e-6 for k, v in pj.items()},
        "events": {"cycles": float(c["cycles"].mean()),
                   "accumulates": float(c["accumulates"].mean()),
                   "weight_bits_read": float(c["weight_reads"].mean()) * C
                   * hw.num.weight_bits,
                   "neuron_updates": neuron_updates, "writebacks": writebacks,
                   "spikes": float(c["spikes"].mean()), "io_words": io_words},
    }


def energy_per_family(hw: HardwareParams, counters: dict[str, np.ndarray] | Activity,
                      families: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """:func:`energy_per_inference` of the same counters (or activity) for each of
    ``families``."""
    return {name: energy_per_inference(hw, counters, name) for name in families}
