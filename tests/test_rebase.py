"""bench/rebase.py: the calibration moves to new sources only when its designs are unchanged.

A tiny calibration of one core point and one shell point stands in for the committed one:
generating it takes seconds, and the checks are the same ones over fewer designs.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import pytest

from spinal_hw import resources
from spinal_hw.shell.regmap import stream_bytes

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import rebase  # noqa: E402
from estimate import point_hw  # noqa: E402

CORE = [6, 8, 1, 6, 2, 2, False, 2, {}]
SHELL = [6, 8, 1, 6, 2, 2, False, 2, {"weight_budget_kbit": 0, "external_bus_bits": 64}]


@pytest.fixture(scope="module")
def recorded() -> dict:
    """The tiny calibration, fitted (by its digests) on today's sources, with its keys."""
    core, shell = point_hw(CORE), point_hw(SHELL)
    calibration = {
        "generator_sha256": resources.generator_digest(),
        "points": [{"point": CORE, "features": resources.features(core),
                    "synthesis": {"ice40": {"total": {}}, "ecp5": {"total": {}}}}],
        "shell": {"axi": {
            "shell_sha256": resources.shell_digest(),
            "points": [{"point": SHELL, "features": resources.features(shell),
                        "shell_features": resources.shell_features(shell),
                        "stream_bytes": list(stream_bytes(shell)),
                        "synthesis": {"ice40": {"total": {}}}, "bare": {"ice40": {}}}]}}}
    return rebase.record(calibration)


def _from_older_sources(calibration: dict) -> dict:
    old = copy.deepcopy(calibration)
    old["generator_sha256"] = "0" * 64
    old["shell"]["axi"]["shell_sha256"] = "1" * 64
    return old


def test_record_stores_a_key_per_synthesised_family_of_every_point(recorded):
    core, = recorded["points"]
    assert set(core["keys"]) == {"ice40", "ecp5"} and core["keys"]["ice40"] != core["keys"][
        "ecp5"]
    shell, = recorded["shell"]["axi"]["points"]
    assert set(shell["keys"]) == set(shell["bare_keys"]) == {"ice40"}
    assert shell["keys"]["ice40"] != shell["bare_keys"]["ice40"]


def test_unchanged_designs_move_both_digests_to_todays_sources(recorded):
    moved, step = rebase.rebase(_from_older_sources(recorded))
    assert moved["generator_sha256"] == resources.generator_digest()
    assert moved["shell"]["axi"]["shell_sha256"] == resources.shell_digest()
    assert step["generator_sha256"] == ["0" * 64, resources.generator_digest()]
    assert step["shell_sha256"] == ["1" * 64, resources.shell_digest()]
    assert step["core_jobs"] == 2 and step["shell_jobs"] == 2
    assert moved["rebased"] == [step]
    assert moved["points"] == recorded["points"]


def test_a_design_whose_verilog_changed_is_refused_naming_it(recorded):
    old = _from_older_sources(recorded)
    old["points"][0]["keys"]["ecp5"] = "f" * 64
    with pytest.raises(rebase.StaleCalibration,
                       match=r"core point \[6, 8, .*\] on ecp5: its Verilog or memory images "
                             r"changed; run bench/estimate.py --calibrate"):
        rebase.rebase(old)


def test_changed_model_quantities_are_refused(recorded):
    old = _from_older_sources(recorded)
    old["points"][0]["features"]["pe_array"]["pe"] += 1
    with pytest.raises(rebase.StaleCalibration, match=r"quantities \(features\) changed"):
        rebase.rebase(old)


def test_a_changed_shell_design_leaves_the_shell_stale_and_moves_the_core(recorded):
    old = _from_older_sources(recorded)
    old["shell"]["axi"]["points"][0]["bare_keys"]["ice40"] = "f" * 64
    moved, step = rebase.rebase(old)
    assert moved["generator_sha256"] == resources.generator_digest()
    assert moved["shell"]["axi"]["shell_sha256"] == "1" * 64
    assert step["shell"].startswith("left stale: shell point")
    assert "bare core's Verilog" in step["shell"]


def test_points_without_keys_are_refused(recorded):
    old = _from_older_sources(recorded)
    del old["points"][0]["keys"]
    with pytest.raises(rebase.StaleCalibration, match="has no recorded keys"):
        rebase.rebase(old)


def test_record_refuses_a_calibration_of_other_sources(recorded):
    with pytest.raises(rebase.StaleCalibration, match="fitted on other generator sources"):
        rebase.record(_from_older_sources(recorded))


def test_the_committed_calibration_holds_a_key_for_every_synthesis():
    calibration = resources.load_calibration()
    for p in calibration["points"]:
        assert set(p["keys"]) == set(p["synthesis"]), p["point"]
    for p in calibration["shell"]["axi"]["points"]:
        assert set(p["keys"]) == set(p["synthesis"]) and set(p["bare_keys"]) == set(p["bare"])


def test_a_calibration_sweep_records_the_keys_rebase_computes(tmp_path):
    # The keys bench/estimate.py --calibrate stores are those of the jobs Yosys ran; rebase
    # must compute the same ones from the sources, or no calibration could ever move.
    from estimate import calibration_sweep

    p, = calibration_sweep(tmp_path / "cache", None, [tuple(CORE)], ("ice40",),
                           progress=False)
    assert p["keys"] == rebase._core_today(p)["keys"]
    assert p["synthesis"]["ice40"]["total"]["lut"] > 0
