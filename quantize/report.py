"""Quantisation report: float model vs integer datapath, as data (JSON) and as a figure.

The data side (:func:`quantization_report`) and the rendering side (:func:`plot_report`,
:func:`format_report`) are kept apart, as hls4ml keeps ``parse_*_report`` apart from
printing.

Two spike agreements are reported per spiking layer, because they answer two questions:

* ``spike_agreement`` (layer-isolated): the layer is fed the float model's own input (its
  spikes, or the quantised latents for the input layer) and its integer spikes are compared
  with the float ones. This is the error the layer's own quantisation adds.
* ``spike_agreement_end_to_end``: the integer network runs on its own spikes, so flips of
  earlier layers propagate. This is what the accelerator does.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from quantize.spinal import SpinalSNN

from .artifact import Artifact
from .golden import GoldenModel
from .quantizer import float_trace

__all__ = ["format_report", "plot_report", "quantization_report"]


def _rate(x: np.ndarray) -> float:
    return float(np.mean(x))


def quantization_report(model: SpinalSNN, artifact: Artifact, latents: np.ndarray,
                        evaluated_on: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Compare ``model`` and ``artifact`` on ``latents``; returns ``(report, plot arrays)``."""
    golden = GoldenModel(artifact)
    trace = float_trace(model, latents)
    xq, clipped = golden.quantize_input(latents)
    result = golden(xq)
    f_spk = [s.numpy() for s in trace.spk]
    f_mem = [m.numpy() for m in trace.mem]
    layers = []
    forced_in = xq.astype(np.int64)
    stream = None
    for k, qlayer in enumerate(artifact.spiking_layers):
        q = result.layers[k]
        # Layer-isolated: this layer's integer neurons on the float network's own input.
        forced, _ = golden.run_layer(qlayer, forced_in, golden.initial_state(len(xq))[k])
        spk_f = f_spk[k].astype(np.int64)
        stream = spk_f if stream is None or not artifact.config.network.residual else (
            stream + spk_f)
        forced_in = stream
        mem_err = q.mem * qlayer.scale - f_mem[k]
        thr = float(np.mean(np.abs(model.spiking_layers[k].threshold.detach().numpy())))
        layers.append({
            "name": qlayer.name,
            "neurons": qlayer.n_out,
            "spike_agreement": float(np.mean(forced.spk == spk_f)),
            "spike_agreement_end_to_end": float(np.mean(q.spk == spk_f)),
            "firing_rate_float": _rate(spk_f),
            "firing_rate_quant": _rate(q.spk),
            "membrane_rmse": float(np.sqrt(np.mean(mem_err ** 2))),
            "membrane_rmse_isolated": float(np.sqrt(np.mean(
                (forced.mem * qlayer.scale - f_mem[k]) ** 2))),
            "mean_abs_threshold": thr,
            "saturation_current": q.sat_z,
            "saturation_membrane": q.sat_mem,
        })
    out = artifact.integrator
    act_f = trace.actions.numpy()
    act_q = golden.dequantize_actions(result.actions_int)
    v_f = trace.mem_out.numpy() @ model.fc3.weight.detach().double().numpy().T
    integ = result.layers[-1]
    err = act_q - act_f
    span = act_f.max(axis=(0, 1)) - act_f.min(axis=(0, 1))
    span = np.where(span > 0, span, 1.0)
    rmse = np.sqrt(np.mean(err ** 2, axis=(0, 1)))
    # Layer-isolated integrator: the folded tail on the float network's own spikes.
    forced_out, _ = golden.run_layer(out, forced_in, golden.initial_state(len(xq))[-1])
    tail_err = golden.dequantize_actions(forced_out.mem + out.out_bias) - act_f
    report = {
        "evaluated_on": evaluated_on,
        "sequences": int(latents.shape[0]),
        "timesteps": int(latents.shape[1]),
        "formats": dataclasses.asdict(artifact.config.numerics),
        "input": {"scale": artifact.input_scale, "clipped": int(clipped),
                  "elements": int(xq.size)},
        "layers": layers,
        "integrator": {
            "name": out.name, "folded": True,
            "membrane_rmse": float(np.sqrt(np.mean((integ.mem * out.scale - v_f) ** 2))),
            "actions_rmse_pct_of_range_isolated": float(
                100 * np.max(np.sqrt(np.mean(tail_err ** 2, axis=(0, 1))) / span)),
            "saturation_current": integ.sat_z,
            "saturation_membrane": integ.sat_mem,
            "saturation_output": result.sat_out,
        },
        "actions": {
            "rmse": float(np.sqrt(np.mean(err ** 2))),
            "max_abs": float(np.abs(err).max()),
            "range": (act_f.max(axis=(0, 1)) - act_f.min(axis=(0, 1))).tolist(),
            "rmse_per_dim": rmse.tolist(),
            "rmse_pct_of_range": float(100 * np.max(rmse / span)),
        },
    }
    # The float network's own sensitivity: the same float model fed the dequantised input
    # words (its input LayerNorm re-normalises them, which moves them by far less than an
    # LSB). The integer datapath cannot be expected to beat this floor.
    sens = float_trace(model, xq * artifact.input_scale)
    sens_err = sens.actions.numpy() - act_f
    report["float_input_sensitivity"] = {
        "spike_agreement": [float(np.mean(s.numpy() == f)) for s, f in zip(sens.spk, f_spk,
                                                                             strict=True)],
        "actions_rmse": float(np.sqrt(np.mean(sens_err ** 2))),
        "rmse_pct_of_range": float(100 * np.max(np.sqrt(np.mean(sens_err ** 2, axis=(0, 1)))
                                                / span)),
    }
    plot = {"act_f": act_f, "act_q": act_q}
    return report, plot


def format_report(report: dict[str, Any]) -> str:
    """A fixed-width table of the report, for terminals and the README."""
    lines = [
        f"evaluated on {report['sequences']} x {report['timesteps']} latents "
        f"({report['evaluated_on']}); input clipped {report['input']['clipped']} of "
        f"{report['input']['elements']}",
        f"{'layer':<28}{'agree':>9}{'agree e2e':>11}{'rate f':>8}{'rate q':>8}"
        f"{'mem rmse':>10}{'sat z/m':>9}",
    ]
    for r in report["layers"]:
        lines.append(
            f"{r['name']:<28}{100 * r['spike_agreement']:>8.2f}%"
            f"{100 * r['spike_agreement_end_to_end']:>10.2f}%"
            f"{r['firing_rate_float']:>8.3f}{r['firing_rate_quant']:>8.3f}"
            f"{r['membrane_rmse_isolated']:>10.4f}"
            f"{r['saturation_current']:>5}/{r['saturation_membrane']}")
    a, i = report["actions"], report["integrator"]
    sens = report["float_input_sensitivity"]
    lines.append(f"float model on the quantised inputs alone: action rmse "
                 f"{sens['actions_rmse']:.4f} ({sens['rmse_pct_of_range']:.2f} % of range), "
                 f"spike agreement " + ", ".join(f"{100 * a:.2f}%" for a in
                                                 sens["spike_agreement"]))
    lines.append(f"integrator (folded tail) on the float spikes: action rmse "
                 f"{i['actions_rmse_pct_of_range_isolated']:.2f} % of range; saturations "
                 f"{i['saturation_current']}/{i['saturation_membrane']}/"
                 f"{i['saturation_output']}")
    lines.append(f"actions end to end: rmse {a['rmse']:.4f} ({a['rmse_pct_of_range']:.2f} % of "
                 f"range, worst dim), max abs {a['max_abs']:.4f}")
    return "\n".join(lines)


def plot_report(report: dict[str, Any], plot: dict[str, np.ndarray], path) -> None:
    """Write the report figure (agreement, firing rates, action scatter) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    layers = report["layers"]
    names = [r["name"].replace("mlp_resnet_blocks.", "block ").replace(".ffn.2", "")
             for r in layers]
    x = np.arange(len(layers))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    ax = axes[0]
    ax.bar(x - 0.2, [100 * r["spike_agreement"] for r in layers], 0.4, label="layer-isolated")
    ax.bar(x + 0.2, [100 * r["spike_agreement_end_to_end"] for r in layers], 0.4,
           label="end to end")
    ax.set_ylim(min(90, *(100 * r["spike_agreement_end_to_end"] for r in layers)) - 1, 100.5)
    ax.set_xticks(x, names)
    ax.set_ylabel("spike agreement (%)")
    ax.legend(loc="lower left")
    ax = axes[1]
    ax.bar(x - 0.2, [r["firing_rate_float"] for r in layers], 0.4, label="float")
    ax.bar(x + 0.2, [r["firing_rate_quant"] for r in layers], 0.4, label="integer")
    ax.set_xticks(x, names)
    ax.set_ylabel("firing rate")
    ax.legend()
    ax = axes[2]
    af, aq = plot["act_f"].reshape(-1), plot["act_q"].reshape(-1)
    ax.plot(af, aq, ".", ms=2, alpha=0.5)
    lo, hi = float(min(af.min(), aq.min())), float(max(af.max(), aq.max()))
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
    ax.set_xlabel("float action")
    ax.set_ylabel("integer action (dequantised)")
    ax.set_title(f"RMSE {report['actions']['rmse']:.4f} "
                 f"({report['actions']['rmse_pct_of_range']:.2f} % of range)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
