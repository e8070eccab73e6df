"""Carry the resource calibration over to generator sources whose designs are unchanged.

Usage::

    .venv/bin/python bench/rebase.py --record   # on the sources the calibration was fitted on
    .venv/bin/python bench/rebase.py            # after a change: check, then move the digests

The calibration (``spinal_hw/configs/resources/calibration.json``, written by
``bench/estimate.py --calibrate`` and ``--calibrate-shell``) names the generator's sources
(``generator_sha256``) and the shell's (``shell.axi.shell_sha256``) by digest, and a byte
changed in any of them makes it stale: ``estimate`` reports
``calibrated_on_this_generator: false``, and a cold calibration takes one to two hours of
Yosys on two cores. Yet a change that gives every calibration design the same Yosys inputs
(a refactor, a docstring, host-side code in a generator module) cannot change one
synthesised cell. Each synthesis job's key (:func:`spinal_hw.estimate.synthesis_key`) is
the SHA-256 of the Verilog, the memory images, the script and the Yosys version, so equal
keys mean equal inputs to the same deterministic tool.

``--record`` stores, beside each calibration point, the keys of its jobs and nothing else:
it refuses unless the digests show the calibration was fitted on today's sources. Without
it, the keys and the model's quantities (:func:`spinal_hw.resources.features` and the
shell's) of every point are computed again from today's sources; when all are equal the
digests move to today's and ``rebased`` records the step, else nothing is written and the
command names the first design that differs (exit 1: calibrate again). Generating the 52
designs (no synthesis) takes about three minutes here.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from estimate import point_hw

from spinal_hw import resources
from spinal_hw.estimate import design_jobs
from spinal_hw.shell.regmap import stream_bytes

__all__ = ["StaleCalibration", "rebase", "record"]


class StaleCalibration(Exception):
    """The calibration does not hold for today's sources, or cannot be shown to."""


def _keys(point: list, families: list[str], shell: str = "none") -> dict[str, str]:
    jobs, = design_jobs([point_hw(point)], families, shell=shell)
    return {job.family: job.key for job in jobs}


def _core_today(p: dict) -> dict[str, Any]:
    return {"keys": _keys(p["point"], list(p["synthesis"])),
            "features": resources.features(point_hw(p["point"]))}


def _shell_today(p: dict) -> dict[str, Any]:
    hw = point_hw(p["point"])
    families = list(p["synthesis"])
    return {"keys": _keys(p["point"], families, shell="axi"),
            "bare_keys": _keys(p["point"], list(p["bare"])),
            "features": resources.features(hw), "shell_features": resources.shell_features(hw),
            "stream_bytes": list(stream_bytes(hw))}


def _shell(calibration: dict) -> dict | None:
    return calibration.get("shell", {}).get("axi")


def _normal(value: Any) -> Any:
    # As the calibration file holds it: tuples are lists, keys are strings.
    return json.loads(json.dumps(value))


def record(calibration: dict) -> dict:
    """``calibration`` with each point's synthesis keys; the shell section's too when its
    digest is today's (a stale one is left without keys).

    Raises
    ------
    StaleCalibration
        The core calibration was not fitted on today's generator sources.
    """
    if calibration.get("generator_sha256") != resources.generator_digest():
        raise StaleCalibration("the calibration was fitted on other generator sources than "
                               "today's: record its keys on those sources (git checkout of "
                               "the commit that calibrated), or calibrate again")
    out = _normal(calibration)
    for p in out["points"]:
        p["keys"] = _core_today(p)["keys"]
    section = _shell(out)
    if section is not None and section.get("shell_sha256") == resources.shell_digest():
        for p in section["points"]:
            got = _shell_today(p)
            p["keys"], p["bare_keys"] = got["keys"], got["bare_keys"]
    return out


def _differences(name: str, p: dict, today: dict[str, Any]) -> list[str]:
    point = json.dumps(p["point"])
    if "keys" not in p:
        return [f"{name} point {point} has no recorded keys (bench/rebase.py --record on the "
                f"sources it was fitted on)"]
    out = []
    for field, recorded in (("keys", p["keys"]), ("bare_keys", p.get("bare_keys"))):
        if field not in today:
            continue
        for fam, key in today[field].items():
            if recorded.get(fam) != key:
                what = "its bare core's" if field == "bare_keys" else "its"
                out.append(f"{name} point {point} on {fam}: {what} Verilog or memory images "
                           f"changed")
    for field in ("features", "shell_features", "stream_bytes"):
        if field in today and _normal(today[field]) != p.get(field):
            out.append(f"{name} point {point}: the model's quantities ({field}) changed")
    return out


def rebase(calibration: dict) -> tuple[dict, dict[str, Any]]:
    """``calibration`` with its digests moved to today's sources, and what was checked.

    Every core point's synthesis keys and quantities must be today's. The shell section's
    digest moves too when its points' keys (recorded while it was fresh) and quantities are
    today's as well; otherwise it is left as it was, stale, and the summary says why.

    Raises
    ------
    StaleCalibration
        A core point differs or has no keys (the message names the first and the count).
    """
    new_core = resources.generator_digest()
    old_core = calibration.get("generator_sha256")
    problems = [d for p in calibration["points"] for d in _differences("core", p,
                                                                       _core_today(p))]
    if problems:
        raise StaleCalibration(f"{problems[0]}" + (f" (and {len(problems) - 1} more)"
                                                   if len(problems) > 1 else "")
                               + "; run bench/estimate.py --calibrate")
    out = _normal(calibration)
    out["generator_sha256"] = new_core
    step: dict[str, Any] = {"generator_sha256": [old_core, new_core],
                            "core_jobs": sum(len(p["keys"]) for p in out["points"])}
    section = _shell(out)
    if section is not None:
        old_shell = section.get("shell_sha256")
        shell_problems = [d for p in section["points"]
                          for d in _differences("shell", p, _shell_today(p))]
        if shell_problems:
            step["shell"] = f"left stale: {shell_problems[0]}"
        else:
            section["shell_sha256"] = resources.shell_digest()
            step["shell_sha256"] = [old_shell, section["shell_sha256"]]
            step["shell_jobs"] = sum(len(p["keys"]) + len(p["bare_keys"])
                                     for p in section["points"])
    out.setdefault("rebased", []).append(step)
    return out, step


def _write(data: dict) -> None:
    out = resources.CALIBRATION_FILE
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", action="store_true",
                        help="store the synthesis keys of a calibration fitted on today's "
                             "sources")
    args = parser.parse_args(argv)
    calibration = resources.load_calibration()
    try:
        if args.record:
            data = record(calibration)
            summary: dict[str, Any] = {"recorded": sum(len(p["keys"])
                                                       for p in data["points"])}
            if (section := _shell(data)) and "keys" in section["points"][0]:
                summary["recorded_shell"] = sum(len(p["keys"]) + len(p["bare_keys"])
                                                for p in section["points"])
        else:
            data, summary = rebase(calibration)
    except StaleCalibration as err:
        print(f"bench/rebase.py: {err}", file=sys.stderr)
        return 1
    _write(data)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
