"""The quantiser: exact folds, calibrated formats, accuracy, and its refusals."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
import torch

from quantize.golden import GoldenModel, normalise_latents
from quantize.latents import synthetic_latents
from quantize.quantizer import float_layers, float_trace, load_latents, quantize_model
from quantize.report import quantization_report
from quantize.spinal import build_model
from spinal_hw.config import Config, NetworkConfig
from spinal_hw.errors import InputError, QuantizationError

from .conftest import energise, quantised


def ln_hat(y, eps):
    return (y - y.mean(-1, keepdims=True)) / np.sqrt(y.var(-1, keepdims=True) + eps)


@pytest.mark.parametrize("residual", [False, True])
def test_folded_float_network_reproduces_the_model(residual):
    """The algebra of every fold, in float64: spike-count LayerNorm form and the tail."""
    net = NetworkConfig(d_in=9, hidden=14, blocks=2, integrator=11, d_out=4, timesteps=5,
                        residual=residual)
    model = energise(build_model(net, 4), 3.0)
    x = synthetic_latents(8, 5, 9, 0).astype(np.float64)
    trace = float_trace(model, x)
    layers = float_layers(model)
    eps = net.ln_eps
    y = normalise_latents(x, True, eps)
    stream = None
    for k, fl in enumerate(layers):
        if fl.norm:
            n = y.shape[-1]
            a = y @ fl.weight.T
            s1, s2 = y.sum(-1), (y * y).sum(-1)
            v = n * s2 - s1 * s1
            cur = (n * a - s1[..., None] * fl.weight.sum(1)) / np.sqrt(v + eps * n * n)[
                ..., None] + fl.bias
            assert np.allclose(cur, ln_hat(y, eps) @ fl.weight.T + fl.bias, atol=1e-9)
        else:
            cur = y @ fl.weight.T + fl.bias
        mem = np.zeros(cur.shape[-1])
        mems = []
        for t in range(cur.shape[1]):
            reset = (mem > fl.threshold) * fl.threshold if fl.kind == "lif" else 0
            mem = fl.beta * mem + cur[:, t] - reset
            mems.append(mem)
        mems = np.stack(mems, 1)
        if fl.kind == "lif":
            assert np.allclose(mems, trace.mem[k].numpy(), atol=1e-9)
            spk = (mems > fl.threshold).astype(np.float64)
            stream = spk if stream is None or not residual else stream + spk
            y = stream
    assert np.allclose(mems + layers[-1].out_bias, trace.actions.numpy(), atol=1e-9)


def test_membrane_scales_make_every_layer_track_the_float_model(trained_compact,
                                                               compact_config):
    x = synthetic_latents(128, 4, 64, 3)
    artifact = quantize_model(trained_compact, compact_config, x)
    report, _ = quantization_report(trained_compact, artifact, synthetic_latents(
        256, 4, 64, 4), "held-out")
    for layer in report["layers"]:
        # Stated bound of the float -> integer link (layer-isolated, default formats).
        assert layer["spike_agreement"] >= 0.99, layer
        assert layer["membrane_rmse_isolated"] <= 0.1 * layer["mean_abs_threshold"], layer
        assert layer["saturation_current"] == layer["saturation_membrane"] == 0
    # The folded tail adds almost nothing; the end-to-end error is bounded loosely because
    # it is dominated by the float network's own sensitivity, which the report measures.
    assert report["integrator"]["actions_rmse_pct_of_range_isolated"] <= 1.0
    assert report["actions"]["rmse_pct_of_range"] <= 10.0
    floor = report["float_input_sensitivity"]["rmse_pct_of_range"]
    assert 0 < floor <= report["actions"]["rmse_pct_of_range"] * 1.5


def test_error_shrinks_with_wider_formats(trained_compact, compact_config):
    x = synthetic_latents(128, 4, 64, 3)
    ev = synthetic_latents(256, 4, 64, 4)
    errors = []
    for bits in (6, 8, 12):
        num = dataclasses.replace(compact_config.numerics, weight_bits=bits, input_bits=bits)
        artifact = quantize_model(trained_compact, dataclasses.replace(
            compact_config, numerics=num), x)
        report, _ = quantization_report(trained_compact, artifact, ev, "held-out")
        errors.append(report["actions"]["rmse"])
    assert errors[0] > errors[1] > errors[2]


def test_thresholds_biases_and_scales_are_consistent():
    net = NetworkConfig(d_in=8, hidden=16, blocks=1, integrator=10, d_out=3)
    model, artifact = quantised(net, 1)
    layers = float_layers(model)
    num = artifact.config.numerics
    for fl, q in zip(layers, artifact.layers, strict=True):
        assert np.abs(q.weight).max() == (1 << (num.weight_bits - 1)) - 1
        assert np.allclose(q.bias * q.scale, fl.bias, atol=q.scale.max())
        if q.kind == "lif":
            assert np.allclose(q.threshold * q.scale, fl.threshold, atol=q.scale.max())
        limit = 1 << (num.membrane_bits - 1 - num.membrane_headroom_bits)
        assert np.abs(q.bias).max() <= limit
    assert artifact.layers[0].source == "input" and not artifact.layers[0].norm
    assert artifact.integrator.kind == "integrator" and artifact.integrator.n_out == 3


def test_residual_blocks_read_spike_counts():
    net = NetworkConfig(d_in=5, hidden=8, blocks=3, integrator=6, d_out=2, residual=True)
    _, artifact = quantised(net, 0)
    assert [q.source for q in artifact.layers] == ["input", "spikes", "counts", "counts",
                                                   "counts"]
    assert artifact.layers[2].gain_table.size == 0


def test_product_wider_than_the_contract_is_refused():
    net = NetworkConfig(d_in=4, hidden=1024, blocks=1, integrator=4, d_out=1)
    with pytest.raises(QuantizationError, match=r"the product D\*G needs .* bits"):
        quantised(net, 0, {"weight_bits": 16, "gain_bits": 24}, calib=4)


def test_threshold_that_rounds_to_zero_is_refused():
    net = NetworkConfig(d_in=4, hidden=6, blocks=0, integrator=3, d_out=1)
    model = build_model(net, 0)
    with torch.no_grad():
        model.lif_in.threshold[2] = 1e-9
    config = Config(network=net)
    with pytest.raises(QuantizationError, match=r"key 'lif_in\.threshold' \(layer lif_in "
                                                r"threshold, neuron 2\) rounds to 0 LSBs"):
        quantize_model(model, config, synthetic_latents(8, 4, 4, 0))


def test_per_neuron_integrator_decay_cannot_fold():
    net = NetworkConfig(d_in=4, hidden=6, blocks=0, integrator=3, d_out=1)
    model = build_model(net, 0)
    model.li_out.beta = torch.nn.Parameter(torch.rand(3))
    with pytest.raises(QuantizationError, match=r"key 'li_out\.beta' must be a scalar"):
        quantize_model(model, Config(network=net), synthetic_latents(8, 4, 4, 0))


def test_input_clipping_is_counted():
    net = NetworkConfig(d_in=16, hidden=6, blocks=0, integrator=3, d_out=1)
    _, artifact = quantised(net, 0, {"input_clip_percentile": 90.0})
    x = synthetic_latents(10, 4, 16, 1)
    xq, clipped = GoldenModel(artifact).quantize_input(x)
    raw = np.floor(normalise_latents(x, True, 1e-5) / artifact.input_scale + 0.5)
    assert clipped == int(np.count_nonzero((raw > 127) | (raw < -128))) > 0
    assert xq.min() == -128 and xq.max() == 127


# ----------------------------------------------------------------------------------------
# latents of the wrong T, unreadable latent files, errors naming the checkpoint and key

SMALL = NetworkConfig(d_in=5, hidden=6, blocks=1, integrator=3, d_out=2, timesteps=4)


@pytest.fixture(scope="module")
def small_artifact():
    return quantised(SMALL, 0)[1]


def test_load_latents_refuses_another_T_naming_the_file_and_the_shape(tmp_path):
    path = tmp_path / "x.npy"
    np.save(path, synthetic_latents(3, 2, 5, 0))
    with pytest.raises(InputError, match=r"x\.npy: latents must be \[N, 4, 5\] \(T = "
                                         r"network\.timesteps = 4\), not \[3, 2, 5\]") as info:
        load_latents(path, 5, 4)
    assert "\n" not in str(info.value)
    assert load_latents(path, 5).shape == (3, 2, 5)  # no T given: any T
    assert load_latents(path, 5, 2).shape == (3, 2, 5)


def test_an_empty_file_or_an_npz_named_npy_is_one_line(tmp_path):
    empty = tmp_path / "empty.npy"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.npy: empty file, expected a \.npy array of "
                                         r"latents \[N, 4, 5\]"):
        load_latents(empty, 5, 4)
    archive = tmp_path / "z.npy"
    with open(archive, "wb") as f:
        np.savez(f, x=synthetic_latents(3, 4, 5, 0))
    with pytest.raises(InputError, match=r"z\.npy: a zip archive \(an \.npz, a torch "
                                         r"checkpoint\), expected a \.npy array"):
        load_latents(archive, 5, 4)
    cut = tmp_path / "cut.npy"
    np.save(cut, synthetic_latents(3, 4, 5, 0))
    cut.write_bytes(cut.read_bytes()[:40])
    with pytest.raises(InputError, match=r"cut\.npy: not a readable \.npy array") as info:
        load_latents(cut, 5, 4)
    assert "\n" not in str(info.value)


def test_load_latents_checks_and_loads_through_one_open_file(tmp_path, opened):
    # Checked in one open and loaded in another, a file replaced between the two is
    # checked as one file and loaded as another.
    path = tmp_path / "x.npy"
    np.save(path, synthetic_latents(3, 4, 5, 0))
    opened.clear()
    assert load_latents(path, 5, 4).shape == (3, 4, 5)
    assert opened.count(path) == 1


@pytest.mark.parametrize("backend", ["float", "emulation", "golden"])
def test_numerical_backends_refuse_another_T(small_artifact, backend):
    from quantize.backends import run_backend

    with pytest.raises(InputError, match=r"latents must be \[N, 4, 5\] \(T = network\."
                                         r"timesteps = 4\), not \[2, 2, 5\]"):
        run_backend(backend, small_artifact, synthetic_latents(2, 2, 5, 0))
    with pytest.raises(InputError, match=r"not \[2, 4\]"):
        run_backend(backend, small_artifact, np.zeros((2, 4)))


@pytest.mark.parametrize("backend", ["amaranth", "verilator"])
def test_rtl_backends_refuse_another_T_before_simulating(small_artifact, backend):
    from sim.backends import rtl_result, run_rtl

    with pytest.raises(InputError, match=r"latents must be \[N, 4, 5\].*not \[2, 2, 5\]"):
        rtl_result(backend, small_artifact, synthetic_latents(2, 2, 5, 0))
    with pytest.raises(InputError, match=r"input words must be \[N, 4, 5\].*not \[1, 8, 5\]"):
        run_rtl(backend, small_artifact, np.zeros((1, 8, 5), dtype=np.int64))


def test_calibration_latents_of_another_T_are_refused(tmp_path):
    from quantize.flow import calibration_latents

    model = build_model(SMALL, 0)
    with pytest.raises(InputError, match=r"calibration latents must be \[N, 4, 5\] \(T = "
                                         r"network\.timesteps = 4\), not \[8, 3, 5\]"):
        quantize_model(model, Config(network=SMALL), synthetic_latents(8, 3, 5, 0))
    path = tmp_path / "cal.npy"
    np.save(path, synthetic_latents(8, 3, 5, 0))
    with pytest.raises(InputError, match=r"cal\.npy: latents must be \[N, 4, 5\]"):
        calibration_latents(Config(network=SMALL), 5, path)


def test_a_value_the_formats_cannot_hold_names_the_checkpoint_and_key(tmp_path):
    from quantize.flow import quantize_checkpoint
    from quantize.spinal import UPSTREAM_PREFIX

    model = build_model(SMALL, 0)
    with torch.no_grad():
        model.mlp_resnet_blocks[0].ffn[2].threshold.fill_(1e-12)
    for prefix in ("", UPSTREAM_PREFIX):
        path = tmp_path / f"ckpt{len(prefix)}.pt"
        torch.save({prefix + k: v for k, v in model.state_dict().items()}, path)
        key = re.escape(f"{prefix}mlp_resnet_blocks.0.ffn.2.threshold")
        with pytest.raises(QuantizationError, match=rf"^{re.escape(str(path))}: key '{key}' "
                                                    rf"\(layer mlp_resnet_blocks\.0\.ffn\.2 "
                                                    rf"threshold, neuron 0\) rounds to 0 LSBs"):
            quantize_checkpoint(path, Config(network=SMALL), tmp_path / "art")
    assert not (tmp_path / "art").exists()


def test_out_of_range_biases_name_the_state_dict_key_they_come_from():
    from quantize.quantizer import _to_membrane, state_dict_key

    with pytest.raises(QuantizationError, match=r"^ck\.pt: key 'action_model\.model\.fc1\.bias' "
                                                r"\(layer lif_in bias, neuron 1\) needs 300 "
                                                r"membrane LSBs, outside the 8-bit range"):
        _to_membrane(np.array([3.0, 300.0]), 8, "lif_in", "bias", "ck.pt: ",
                     "action_model.model.")
    # every key named exists in the float state_dict
    net = dataclasses.replace(SMALL, blocks=2, residual=True)
    keys = set(build_model(net, 0).state_dict())
    artifact = quantised(net, 0)[1]
    named = {state_dict_key(q.name, f) for q in artifact.layers
             for f in ("bias", "threshold", "out_bias") if getattr(q, f).size}
    assert named <= keys
    assert named == {"fc1.bias", "lif_in.threshold", "fc2.bias", "fc3.bias",
                     "mlp_resnet_blocks.0.ffn.1.bias", "mlp_resnet_blocks.1.ffn.1.bias",
                     "mlp_resnet_blocks.0.ffn.2.threshold", "mlp_resnet_blocks.1.ffn.2.threshold"}


def test_quantize_checkpoint_replaces_a_foreign_directory_only_when_forced(tmp_path):
    from quantize.artifact import load_artifact
    from quantize.flow import quantize_checkpoint
    from spinal_hw.errors import OutputError

    path = tmp_path / "ckpt.pt"
    torch.save(energise(build_model(SMALL, 0), 3.0).state_dict(), path)
    out = tmp_path / "art"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    config = dataclasses.replace(Config(network=SMALL), numerics=dataclasses.replace(
        Config().numerics, calib_sequences=16))
    with pytest.raises(OutputError, match=r"art: exists and is not"):
        quantize_checkpoint(path, config, out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    artifact, _ = quantize_checkpoint(path, config, out, force=True)
    assert artifact.path is not None
    assert not (out / "notes.txt").exists() and load_artifact(out).layers[0].n_in == 5
    quantize_checkpoint(path, config, out)  # an artifact is replaced without force


def _latents_error(path, d_in=5, timesteps=4) -> str:
    with pytest.raises(InputError) as info:
        load_latents(path, d_in, timesteps)
    return str(info.value)


def test_every_unusable_latents_file_is_named_with_its_reason(tmp_path):
    missing = tmp_path / "missing.npy"
    assert _latents_error(missing) == f"{missing}: no such latents file"
    assert _latents_error(tmp_path) == f"{tmp_path}: cannot read latents (Is a directory)"
    # never unpickled: an object array is refused from its header, whatever it holds
    pickled = tmp_path / "obj.npy"
    np.save(pickled, np.empty((3, 4, 5), dtype=object), allow_pickle=True)
    assert _latents_error(pickled) == (f"{pickled}: latents must be floating point, not object "
                                       f"(Python objects, which are never unpickled)")
    truncated = tmp_path / "truncated.npy"
    truncated.write_bytes(b"\x93NUMPY\x01\x00\x10")  # the header cut short
    assert _latents_error(truncated).startswith(f"{truncated}: not a readable .npy array (")
    ints = tmp_path / "int.npy"
    np.save(ints, np.zeros((3, 4, 5), dtype=np.int32))
    assert _latents_error(ints) == f"{ints}: latents must be floating point, not int32"
    inf = tmp_path / "inf.npy"
    x = synthetic_latents(3, 4, 5, 0)
    x[1, 2, 3] = np.inf
    np.save(inf, x)
    assert _latents_error(inf) == f"{inf}: latents hold NaN or Inf values"


def test_latents_of_any_T_are_described_as_T(tmp_path):
    # timesteps=None accepts any T, and the messages then say T rather than a number
    narrow = tmp_path / "narrow.npy"
    np.save(narrow, synthetic_latents(3, 2, 4, 0))
    assert _latents_error(narrow, timesteps=None) == \
        f"{narrow}: latents must be [N, T, 5], not [3, 2, 4]"
    empty = tmp_path / "empty.npy"
    empty.write_bytes(b"")
    assert _latents_error(empty, timesteps=None) == \
        f"{empty}: empty file, expected a .npy array of latents [N, T, 5]"


def test_the_report_table_prints_every_figure_in_its_column():
    from quantize.report import format_report

    def layer(name, agree, e2e, rate_f, rate_q, rmse, sat_z, sat_m):
        return {"name": name, "spike_agreement": agree, "spike_agreement_end_to_end": e2e,
                "firing_rate_float": rate_f, "firing_rate_quant": rate_q,
                "membrane_rmse_isolated": rmse, "membrane_rmse": 9.9,
                "saturation_current": sat_z, "saturation_membrane": sat_m}

    report = {
        "evaluated_on": "held-out latents", "sequences": 12, "timesteps": 4,
        "input": {"clipped": 3, "elements": 480, "scale": 0.01},
        "layers": [layer("lif_in", 0.98761, 0.97532, 0.1234, 0.1256, 0.012345, 2, 5),
                   layer("mlp_resnet_blocks.0.ffn.2", 1.0, 0.9, 0.05, 0.0631, 1.5, 0, 0)],
        "float_input_sensitivity": {"actions_rmse": 0.04321, "rmse_pct_of_range": 1.234,
                                    "spike_agreement": [0.99, 0.95]},
        "integrator": {"actions_rmse_pct_of_range_isolated": 0.567, "saturation_current": 1,
                       "saturation_membrane": 2, "saturation_output": 3},
        "actions": {"rmse": 0.0789, "rmse_pct_of_range": 2.346, "max_abs": 0.4567},
    }
    # columns: name 28, agreement 9 and 11 (with %), rates 8 each, rmse 10, saturations 9
    assert format_report(report).split("\n") == [
        "evaluated on 12 x 4 latents (held-out latents); input clipped 3 of 480",
        "layer" + " " * 23 + "    agree" + "  agree e2e" + "  rate f" + "  rate q"
        + "  mem rmse" + "  sat z/m",
        "lif_in" + " " * 22 + "   98.76%" + "     97.53%" + "   0.123" + "   0.126"
        + "    0.0123" + "    2/5",
        "mlp_resnet_blocks.0.ffn.2" + " " * 3 + "  100.00%" + "     90.00%" + "   0.050"
        + "   0.063" + "    1.5000" + "    0/0",
        "float model on the quantised inputs alone: action rmse 0.0432 (1.23 % of range), "
        "spike agreement 99.00%, 95.00%",
        "integrator (folded tail) on the float spikes: action rmse 0.57 % of range; "
        "saturations 1/2/3",
        "actions end to end: rmse 0.0789 (2.35 % of range, worst dim), max abs 0.4567",
    ]


def _plotted(report, monkeypatch, path):
    """Write ``report``'s figure to ``path`` and return the figure it drew."""
    from matplotlib.figure import Figure

    from quantize.report import plot_report

    drawn = []
    save = Figure.savefig

    def keep(fig, *args, **kwargs):
        drawn.append(fig)
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    act_f = np.array([[[0.1, -0.2]], [[0.3, 0.5]]])
    plot_report(report, {"act_f": act_f, "act_q": act_f + 0.01}, path)
    (fig,) = drawn
    return fig


def _png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def test_the_report_figure_shows_agreements_rates_and_actions(tmp_path, monkeypatch):
    def layer(name, agree, e2e, rate_f, rate_q):
        return {"name": name, "spike_agreement": agree, "spike_agreement_end_to_end": e2e,
                "firing_rate_float": rate_f, "firing_rate_quant": rate_q}

    report = {"layers": [layer("lif_in", 0.98761, 0.97532, 0.1234, 0.1256),
                         layer("mlp_resnet_blocks.0.ffn.2", 1.0, 0.955, 0.05, 0.0631)],
              "actions": {"rmse": 0.0789, "rmse_pct_of_range": 2.346}}
    fig = _plotted(report, monkeypatch, tmp_path / "report.png")
    # three panels side by side, 13 x 3.8 inches at 110 dpi
    assert _png_size(tmp_path / "report.png") == (1430, 418)
    agree, rates, actions = fig.axes
    boxes = [ax.get_position() for ax in fig.axes]
    assert boxes[0].x1 < boxes[1].x0 and boxes[1].x1 < boxes[2].x0
    assert len({round(b.y0, 6) for b in boxes}) == 1
    for ax, heights, labels, ylabel in [
            (agree, [98.761, 100.0, 97.532, 95.5], ["layer-isolated", "end to end"],
             "spike agreement (%)"),
            (rates, [0.1234, 0.05, 0.1256, 0.0631], ["float", "integer"], "firing rate")]:
        # each layer's two bars side by side around its tick, named by the layer's short name
        assert [t.get_text() for t in ax.get_xticklabels()] == ["lif_in", "block 0"]
        assert list(ax.get_xticks()) == [0, 1]
        np.testing.assert_allclose([p.get_height() for p in ax.patches], heights)
        np.testing.assert_allclose([(p.get_x(), p.get_width()) for p in ax.patches],
                                   [(-0.4, 0.4), (0.6, 0.4), (0.0, 0.4), (1.0, 0.4)],
                                   atol=1e-12)
        assert [t.get_text() for t in ax.get_legend().get_texts()] == labels
        assert ax.get_ylabel() == ylabel
    # agreements: from a point below the lowest (but at most 89 %) to just above 100 %
    assert agree.get_ylim() == (89.0, 100.5)
    scatter, diagonal = actions.get_lines()
    # the actions as points against a dashed black identity line
    assert (scatter.get_marker(), scatter.get_linestyle()) == (".", "None")
    assert (diagonal.get_linestyle(), diagonal.get_color()) == ("--", "k")
    assert scatter.get_xdata().tolist() == [0.1, -0.2, 0.3, 0.5]
    np.testing.assert_allclose(scatter.get_ydata(), [0.11, -0.19, 0.31, 0.51])
    np.testing.assert_allclose(diagonal.get_xydata(), [[-0.2, -0.2], [0.51, 0.51]])
    assert (actions.get_xlabel(), actions.get_ylabel()) == ("float action",
                                                           "integer action (dequantised)")
    assert actions.get_title() == "RMSE 0.0789 (2.35 % of range)"
    report["layers"][1]["spike_agreement_end_to_end"] = 0.5
    low = _plotted(report, monkeypatch, tmp_path / "low.png")
    assert low.axes[0].get_ylim() == (49.0, 100.5)


def test_a_layer_norm_over_a_single_latent_element_quantises():
    # LayerNorm over d_in = 1 outputs its bias whatever the latent (folded into fc1): the
    # normalised latents are 0 by construction, which the quantiser took for all-zero
    # calibration data and refused, though `init` builds such a network.
    net = NetworkConfig(d_in=1, hidden=3, blocks=1, integrator=2, d_out=2, timesteps=2,
                        layer_norm=True)
    model, artifact = quantised(net, 4)
    latents = synthetic_latents(16, 2, 1, 5)
    golden = GoldenModel(artifact)
    xq, _ = golden.quantize_input(latents)
    assert not xq.any()
    actions = golden.dequantize_actions(golden(xq).actions_int)
    with torch.no_grad():
        ref = model(torch.from_numpy(latents).float()).numpy()
    assert np.allclose(actions, ref, atol=1e-2)


def test_a_threshold_below_one_accumulate_lsb_names_the_widths_that_help():
    # At product shift 0 the membrane LSB is one accumulate LSB: a wider membrane does not
    # make it finer, yet the error said to raise numerics.membrane_bits (even at 40 bits).
    net = NetworkConfig(d_in=3, hidden=4, blocks=1, integrator=3, d_out=2, timesteps=2,
                        layer_norm=True)
    coarse = {"weight_bits": 2, "input_bits": 2, "membrane_bits": 40,
              "membrane_headroom_bits": 0}
    with pytest.raises(QuantizationError, match=r"lif_in\.threshold.*rounds to 0 LSBs at "
                                                r"numerics\.membrane_bits = 40; raise "
                                                r"numerics\.weight_bits or "
                                                r"numerics\.input_bits"):
        quantised(net, 1, coarse)
    quantised(net, 1, {**coarse, "input_bits": 8})
    quantised(net, 1, {**coarse, "weight_bits": 8})
