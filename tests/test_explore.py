"""``spinal-hw explore``: ``size``'s sweep, then the best points of its Pareto front
synthesised, with the model's error on each, in size.json and the Pareto figure."""

from __future__ import annotations

import json

import pytest
import yaml

from quantize.flow import untrained_artifact
from spinal_hw import resources
from spinal_hw.config import ArrayConfig, load_config
from spinal_hw.params import HardwareParams
from spinal_hw.size import pareto_front

from .test_cli import cli


@pytest.fixture(scope="module")
def explored(tmp_path_factory):
    """A tiny network (2 -> 4 -> 2 -> 2, two steps), its two best candidates synthesised on
    iCE40 by a local thread pool."""
    d = tmp_path_factory.mktemp("explore")
    cfg = d / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({
        "network": {"d_in": 2, "hidden": 4, "blocks": 1, "integrator": 2, "d_out": 2,
                    "timesteps": 2, "residual": False, "layer_norm": False},
        "array": {"columns": 1, "clock_mhz": 20.0}}))
    argv = ["explore", "--config", cfg, "--latency-budget-ms", 1, "--families", "ice40",
            "--top", 2, "--scheduler", "local", "--cache", d / "cache", "--out", d / "out"]
    return d, argv


def test_explore_synthesises_the_best_pareto_points_and_reports_the_model_error(explored,
                                                                                 capsys):
    d, argv = explored
    assert cli(*argv) == 0
    text = capsys.readouterr().out
    data = json.loads((d / "out" / "size.json").read_text())
    assert (d / "out" / "pareto.png").stat().st_size > 0
    points = data["points"]
    front = pareto_front(points)
    assert data["pareto_front"] == front[:2] and len(data["synthesised"]) == 2
    # The first candidate is size's own choice, the fewest modelled LUTs within the budget.
    assert points[front[0]]["array"] == data["chosen"]["array"]
    assert [i for i, p in enumerate(points) if p.get("synthesised")] == sorted(front[:2])
    assert data["synthesised_on"].startswith("local pool of ")
    cal = resources.load_calibration()
    for rank, entry in enumerate(data["synthesised"]):
        assert entry["rank"] == rank and entry["array"] == points[front[rank]]["array"]
        res = entry["families"]["ice40"]
        assert not res["cached"] and res["synthesis"]["lut"] > 0
        hw = HardwareParams.from_artifact(untrained_artifact(load_config(d / "tiny.yaml")),
                                          ArrayConfig(**entry["array"]))
        model = resources.predict(hw, "ice40", cal)["total"]
        for r in ("lut", "ff", "bram", "dsp"):
            assert res["model"][r] == model[r]
            assert res["relative_error"][r] == pytest.approx(
                (model[r] - res["synthesis"][r]) / max(res["synthesis"][r], 1), abs=1e-4)
        assert f"{entry['columns']:>3} columns" in text and "ice40" in text
    # Again, into its own output: the syntheses come from the cache.
    assert cli(*argv, "--json") == 0
    again = json.loads(capsys.readouterr().out)
    assert all(e["families"]["ice40"]["cached"] for e in again["synthesised"])
    assert [e["families"]["ice40"]["synthesis"] for e in again["synthesised"]] == \
        [e["families"]["ice40"]["synthesis"] for e in data["synthesised"]]


def test_explore_searches_the_pe_kinds_it_is_given(explored, capsys):
    """Both PE kinds by default; ``--pe multiply`` sweeps the multiplying arrays alone (its
    best point is the default run's, so its synthesis comes from the cache)."""
    d, argv = explored
    assert cli(*argv[:-2], "--out", d / "both") == 0
    both = json.loads((d / "both" / "size.json").read_text())
    assert {p["pe"] for p in both["points"]} == {"multiply", "bit_serial"}
    assert cli(*argv[:-2], "--out", d / "multiply", "--pe", "multiply", "--top", 1) == 0
    only = json.loads((d / "multiply" / "size.json").read_text())
    assert {p["pe"] for p in only["points"]} == {"multiply"}
    assert only["chosen"]["pe"] == "multiply"
    capsys.readouterr()


@pytest.mark.parametrize("extra, message", [
    (["--families", "ice40,virtex"], "unknown device family 'virtex'"),
    (["--fmax-device", "LFE5U-25F"], "--fmax-device needs ecp5 among --families"),
    (["--fmax-device", "xc7a35t", "--families", "ecp5"], "not an ECP5 device"),
    (["--scheduler", "udp://x:1"], "--scheduler: expected local, dask-local or "
                                   "tcp://HOST:PORT, not 'udp://x:1'"),
])
def test_bad_explore_options_are_one_line_exit_2_and_write_nothing(explored, tmp_path, capsys,
                                                                    extra, message):
    _, argv = explored
    argv = [*argv[:-4], "--cache", tmp_path / "cache", "--out", tmp_path / "out", *extra]
    assert cli(*argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "cache").exists() and not (tmp_path / "out").exists()


def test_explore_reads_and_checks_the_device_and_its_family_once(explored, tmp_path, capsys,
                                                                  monkeypatch):
    """explore read --device and checked --family against it early (before its synthesis
    options) and again in the sizing inputs shared with size. Once now, with the same
    refusal of a family the device contradicts."""
    import spinal_hw.cli.explore
    import spinal_hw.cli.options
    import spinal_hw.estimate
    import spinal_hw.size
    from spinal_hw.errors import InputError

    calls = {"device": [], "family": []}
    device, sizing_family = spinal_hw.estimate.device, spinal_hw.cli.options.sizing_family

    def counted_device(name):
        calls["device"].append(name)
        return device(name)

    def counted_family(args, dev):
        calls["family"].append(args.family)
        return sizing_family(args, dev)

    def stop(*args, **kwargs):
        raise InputError("stopped at the search")

    monkeypatch.setattr(spinal_hw.estimate, "device", counted_device)
    monkeypatch.setattr(spinal_hw.cli.options, "sizing_family", counted_family)
    # Where explore holds the family check under its own name too.
    monkeypatch.setattr(spinal_hw.cli.explore, "sizing_family", counted_family, raising=False)
    monkeypatch.setattr(spinal_hw.size, "search", stop)
    _, argv = explored
    argv = [*argv[:-4], "--cache", tmp_path / "cache", "--device", "LFE5U-85F",
            "--families", "ecp5"]
    for given, message in ((["--family", "ecp5"], "stopped at the search"),
                           (["--family", "ice40"], "--family ice40: --device LFE5U-85F is an "
                                                   "ecp5 device")):
        calls = {"device": [], "family": []}
        assert cli(*argv, *given, "--out", tmp_path / "out") == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
        assert calls == {"device": ["LFE5U-85F"], "family": [given[1]]}, calls
    assert not (tmp_path / "out").exists()
