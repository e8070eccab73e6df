"""bench/estimate.py's calibration: each job's synthesis key is recorded, and a later
calibration takes the recorded result of a job with the same key instead of running Yosys.

Equal keys are equal Yosys inputs (:func:`spinal_hw.estimate.synthesis_key`: the Verilog,
the memory images, the script and the Yosys version), so a generator change that leaves a
design's Verilog as it was costs no synthesis of it. A one-point sweep of a tiny design
stands in for the committed calibration's 52 designs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from spinal_hw import estimate, resources
from spinal_hw.executor import ExecutorError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from estimate import (  # noqa: E402
    _reused,
    calibration_sweep,
    fit_errors,
    holdout,
    point_hw,
    recorded_results,
    shell_sweep,
)

CORE = (6, 8, 1, 6, 2, 2, False, 2, {})
SHELL = (6, 8, 1, 6, 2, 2, False, 2, {"weight_budget_kbit": 0, "external_bus_bits": 64})


class Ran(Exception):
    """Yosys was asked to run."""


def _no_yosys(monkeypatch):
    def refuse(job, *args, **kwargs):
        raise Ran(job.family)

    monkeypatch.setattr(estimate, "run_synthesis", refuse)


def _keys(point, families, shell="none"):
    jobs, = estimate.design_jobs([point_hw(point)], families, shell=shell, **estimate.SWEEP_FLOW)
    return {job.family: job.key for job in jobs}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The tiny design synthesised for iCE40 by a calibration sweep (Yosys runs)."""
    cache = tmp_path_factory.mktemp("calibration") / "cache"
    return calibration_sweep(cache, None, [CORE], ("ice40",), progress=False)


def test_a_sweep_records_the_keys_of_the_jobs_yosys_ran(swept):
    record, = swept
    assert record["keys"] == _keys(CORE, ["ice40"])
    assert record["synthesis"]["ice40"]["total"]["lut"] > 0
    assert _reused([dict(record)]) == {"reused": 0, "synthesised": 1, "from_cache": 0}


def test_a_recorded_result_is_reused_without_yosys(swept, tmp_path, monkeypatch):
    _no_yosys(monkeypatch)
    first, = swept
    known = recorded_results({"points": [first]})
    again, = calibration_sweep(tmp_path / "empty", None, [CORE], ("ice40",), progress=False,
                               known=known)
    assert again["synthesis"] == first["synthesis"] and again["keys"] == first["keys"]
    assert _reused([again]) == {"reused": 1, "synthesised": 0, "from_cache": 0}


def test_a_job_whose_key_changed_is_synthesised_again(swept, tmp_path, monkeypatch):
    _no_yosys(monkeypatch)
    first, = swept
    other = {**first, "keys": {"ice40": "0" * 64}}    # as a generator change would leave it
    # The executor reports the task that raised, naming the exception.
    with pytest.raises(ExecutorError, match=r"ice40 failed on every try: Ran: ice40"):
        calibration_sweep(tmp_path / "empty", None, [CORE], ("ice40",), progress=False,
                          known=recorded_results({"points": [other]}))


def test_the_shell_sweep_reuses_its_shell_and_bare_results(tmp_path, monkeypatch):
    # Recorded numbers Yosys never made: a reused job must give exactly these.
    shell = {"blocks": {"shell": {"lut": 7}}, "total": {"lut": 11}, "seconds": 1.5}
    calibration = {"points": [], "shell": {"axi": {"points": [{
        "point": list(SHELL), "synthesis": {"ice40": shell}, "bare": {"ice40": {"lut": 5}},
        "keys": _keys(SHELL, ["ice40"], "axi"), "bare_keys": _keys(SHELL, ["ice40"])}]}}}
    _no_yosys(monkeypatch)
    record, = shell_sweep(tmp_path / "empty", None, [SHELL], ("ice40",), progress=False,
                          known=recorded_results(calibration))
    assert record["synthesis"]["ice40"] == shell and record["bare"]["ice40"] == {"lut": 5}
    assert _reused([record]) == {"reused": 2, "synthesised": 0, "from_cache": 0}


def test_the_committed_calibration_holds_a_key_for_every_synthesis():
    calibration = resources.load_calibration()
    for p in calibration["points"]:
        assert set(p["keys"]) == set(p["synthesis"]), p["point"]
    for p in calibration["shell"]["axi"]["points"]:
        assert set(p["keys"]) == set(p["synthesis"]) and set(p["bare_keys"]) == set(p["bare"])


def test_fit_errors_are_the_committed_models_and_holdout_predicts_each_design_unseen():
    """--fit-errors takes the committed coefficients as they are (its worst errors are what
    tests/test_resources.py bounds); --holdout refits without the design it predicts, so on
    a design that alone carries a quantity it misses by more."""
    cal = resources.load_calibration()
    fit = fit_errors(cal)
    assert fit["designs"] == len(cal["points"])
    assert len(fit["rows"]) == sum(len(p["synthesis"]) for p in cal["points"])
    row = fit["rows"][0]
    point = cal["points"][0]
    synth = point["synthesis"][row["family"]]["total"]["lut"]
    model = sum(b["lut"] for b in resources.evaluate(cal["coefficients"][row["family"]],
                                                     point["features"]).values())
    assert row["relative_error"]["lut"] == round((model - synth) / synth, 4)
    rp = [r for r in fit["rows"] if r["point"][8].get("dataflow") == "row_parallel"]
    assert rp and fit["worst_abs_relative_error_row_parallel"]["lut"] == max(
        abs(r["relative_error"]["lut"]) for r in rp)
    assert fit["worst_abs_relative_error"]["lut"] == max(
        abs(r["relative_error"]["lut"]) for r in fit["rows"] if r not in rp)
    points = cal["points"][:6]
    held = holdout({**cal, "points": points}, "local")
    without = resources.fit(points[1:])[row["family"]]
    model = sum(b["lut"] for b in resources.evaluate(without, point["features"]).values())
    assert held["designs"] == 6
    assert held["rows"][0]["relative_error"]["lut"] == round((model - synth) / synth, 4)
