"""The mutation report of ``make mutation``: mutmut's results as docs/mutation.md and JSON.

Reads what ``mutmut run`` left in ``mutants/`` (one ``<module>.py.meta`` per mutated file:
the exit status of the tests on every mutant) and writes, per module, the mutants, killed,
survived, timeout and score, and every mutant that no test killed with its diff line and
its disposition. The figures come from the run only; the dispositions come from
``docs/mutation_notes.yaml``, a list of entries matched by module, function and the
changed line (mutmut's mutant numbers move when a function is edited; these do not)::

    - module: neurovla_host/reflex.py
      function: spike_onsets
      minus: "if departure > threshold:"
      plus: "if departure >= threshold:"
      disposition: killed by tests/test_reflex.py::test_a_spike_exactly_at_the_threshold

A note whose mutant the run now kills is listed as such (the test named in it did its job);
a note that matches no mutant of the run is listed as stale.

The score is ``(killed + timeout) / checked``: a timeout is a mutant the tests stopped (an
endless loop, say); a mutant that no selected test reaches ("no tests") counts against it.

Run from the repository root, after ``mutmut run`` (``make mutation`` does both).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tomllib
from fnmatch import fnmatch
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
#: Relative: read in the project copy :func:`main` changes into (``--project``).
MUTANTS = Path("mutants")
NOTES = ROOT / "docs" / "mutation_notes.yaml"

# mutmut's exit status of a mutant's tests -> its verdict (mutmut.stats.status_by_exit_code)
KILLED = {1, 3, 37}
TIMEOUT = {24, -24, 152, 255, 36}
SURVIVED = {0}
NO_TESTS = {5, 33}
NOT_CHECKED = {None, 34, 2}


def verdict(code: int | None) -> str:
    """The verdict of one mutant from the exit status of its tests."""
    if code in KILLED:
        return "killed"
    if code in TIMEOUT:
        return "timeout"
    if code in SURVIVED:
        return "survived"
    if code in NO_TESTS:
        return "no tests"
    if code in NOT_CHECKED:
        return "not checked"
    return "suspicious"


def configured_modules(pyproject: Path) -> list[str]:
    """The ``only_mutate`` patterns of ``[tool.mutmut]``."""
    return tomllib.loads(pyproject.read_text())["tool"]["mutmut"]["only_mutate"]


def function_of(name: str, module: str) -> str:
    """``quantize.golden.xǁGoldenǁstep__mutmut_3`` -> ``Golden.step``."""
    prefix = module[:-3].replace("/", ".") + "."
    tail = name[len(prefix):].rsplit("__mutmut_", 1)[0]
    if tail.startswith("xǁ"):
        return ".".join(part for part in tail[2:].split("ǁ") if part)
    return tail[2:] if tail.startswith("x_") else tail


def changed_lines(name: str, module: str) -> tuple[str, str]:
    """The first removed and added line of a mutant's diff, stripped (mutmut's own diff)."""
    from mutmut.mutation.diff_apply import get_diff_for_mutant

    diff = get_diff_for_mutant(name, path=module).splitlines()
    minus = [line[1:].strip() for line in diff[2:] if line.startswith("-")]
    plus = [line[1:].strip() for line in diff[2:] if line.startswith("+")]
    return (minus[0] if minus else ""), (plus[0] if plus else "")


def load_notes(path: Path) -> list[dict]:
    """The committed dispositions (an empty list when the file is absent)."""
    if not path.exists():
        return []
    notes = yaml.safe_load(path.read_text()) or []
    for note in notes:
        missing = {"module", "function", "minus", "plus", "disposition"} - set(note)
        if missing:
            raise SystemExit(f"{path}: a note lacks {sorted(missing)}: {note}")
    return notes


def worst_case_seconds() -> dict[str, float]:
    """Seconds of the tests that reach each mutated function (mutmut's stats run): what a
    surviving mutant of that function costs, an upper bound for a killed one."""
    path = MUTANTS / "mutmut-stats.json"
    if not path.exists():
        return {}
    stats = json.loads(path.read_text())
    durations = stats["duration_by_test"]
    return {function: sum(durations.get(test, 0.0) for test in tests)
            for function, tests in stats["tests_by_mangled_function_name"].items()}


def collect(patterns: list[str]) -> dict[str, list[dict]]:
    """Every mutant of the configured modules: name, function, verdict, worst-case seconds."""
    cost = worst_case_seconds()
    modules: dict[str, list[dict]] = {}
    for meta in sorted(MUTANTS.rglob("*.py.meta")):
        module = meta.relative_to(MUTANTS).as_posix()[: -len(".meta")]
        if not any(fnmatch(module, p) for p in patterns):
            continue
        data = json.loads(meta.read_text())
        rows = []
        for name, code in sorted(data["exit_code_by_key"].items(),
                                 key=lambda kv: _natural(kv[0])):
            rows.append(dict(name=name, function=function_of(name, module),
                             verdict=verdict(code),
                             seconds=cost.get(name.rsplit("__mutmut_", 1)[0], 0.0)))
        if rows:  # a module without code to mutate (an empty __init__.py) has no line
            modules[module] = rows
    return modules


def _natural(name: str) -> tuple[str, int]:
    stem, _, number = name.rpartition("__mutmut_")
    return stem, int(number) if number.isdigit() else 0


def summarise(rows: list[dict]) -> dict:
    """Counts and score of one module's mutants (``None`` score when none was checked)."""
    counts = {v: sum(r["verdict"] == v for r in rows)
              for v in ("killed", "timeout", "survived", "no tests", "suspicious",
                        "not checked")}
    checked = len(rows) - counts["not checked"]
    caught = counts["killed"] + counts["timeout"]
    seconds = sum(r["seconds"] or 0.0 for r in rows)
    return dict(mutants=len(rows), checked=checked, **counts,
                score=round(100.0 * caught / checked, 1) if checked else None,
                worst_case_test_s=round(seconds))


def build(patterns: list[str], notes: list[dict]) -> dict:
    """The whole report as one JSON-able record."""
    modules = collect(patterns)
    by_key = {(n["module"], n["function"], n["minus"], n["plus"]): n for n in notes}
    used = set()
    survivors, killed_notes = [], []
    for module, rows in modules.items():
        for row in rows:
            if row["verdict"] not in ("survived", "no tests", "suspicious"):
                continue
            minus, plus = changed_lines(row["name"], module)
            key = (module, row["function"], minus, plus)
            note = by_key.get(key)
            if note:
                used.add(key)
            disposition = note["disposition"] if note else None
            if disposition and disposition.startswith("killed by"):
                # the note's test has not been run on this mutant yet, or no longer kills it
                disposition = f"**not confirmed**: the note says {disposition}"
            survivors.append(dict(module=module, name=row["name"], function=row["function"],
                                  verdict=row["verdict"], minus=minus, plus=plus,
                                  disposition=disposition))
    pending = []
    for key, note in by_key.items():
        if key in used:
            continue
        module, function = key[0], key[1]
        match = [r for r in modules.get(module, []) if r["function"] == function
                 and r["verdict"] in ("killed", "timeout", "not checked")
                 and changed_lines(r["name"], module) == key[2:]]
        entry = dict(module=module, function=function, minus=key[2], plus=key[3],
                     disposition=note["disposition"],
                     name=match[0]["name"] if match else None,
                     verdict=match[0]["verdict"] if match else None)
        (pending if entry["verdict"] == "not checked" else killed_notes).append(entry)
    summary = {m: summarise(rows) for m, rows in modules.items()}
    everything = [r for rows in modules.values() for r in rows]
    total = summarise(everything)
    configured = [p for p in patterns
                  if not any(fnmatch(m, p) for m in modules)]
    return dict(tool="mutmut " + _mutmut_version(), modules=summary, total=total,
                not_run=configured, survivors=survivors,
                killed_notes=[k for k in killed_notes if k["name"]],
                pending_notes=pending,
                stale_notes=[k for k in killed_notes if not k["name"]])


def _mutmut_version() -> str:
    from importlib.metadata import version

    return version("mutmut")


def markdown(report: dict) -> str:
    """docs/mutation.md from the record."""
    t = report["total"]
    lines = [
        "# Mutation testing",
        "",
        "Written by `make mutation` (`bench/mutation.py` from the results of "
        f"{report['tool']}); edit `docs/mutation_notes.yaml` for the dispositions, never "
        "this file. Configuration: `[tool.mutmut]` in `pyproject.toml`.",
        "",
        *([f"The results are those of a run on commit {report['commit']}.", ""]
          if report.get("commit") else []),
        "Score = (killed + timeout) / checked; a mutant no selected test reaches counts "
        "against it. A mutant is *checked* once its tests have run; *not checked* ones were "
        "generated but not run (a partial run).",
        "",
        f"**Overall: {_pct(t['score'])}** ({t['killed'] + t['timeout']} of {t['checked']} "
        f"checked mutants caught; {t['mutants']} generated, {t['not checked']} not checked).",
        "",
        f"Survivors: {_count(report, 'explained')} explained, "
        f"{_count(report, 'unexplained')} unexplained, {_count(report, 'unconfirmed')} with a "
        "killing test not yet confirmed by a run; "
        f"{len(report['killed_notes'])} survivors of earlier runs are now killed.",
        "",
        "| module | mutants | checked | killed | timeout | survived | no tests | suspicious "
        "| score | worst-case test time (s) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for module, s in report["modules"].items():
        lines.append(f"| `{module}` | {s['mutants']} | {s['checked']} | {s['killed']} | "
                     f"{s['timeout']} | {s['survived']} | {s['no tests']} | "
                     f"{s['suspicious']} | {_pct(s['score'])} | {s['worst_case_test_s']} |")
    lines.append(f"| **all** | {t['mutants']} | {t['checked']} | {t['killed']} | "
                 f"{t['timeout']} | {t['survived']} | {t['no tests']} | {t['suspicious']} | "
                 f"**{_pct(t['score'])}** | {t['worst_case_test_s']} |")
    lines += ["", "Worst-case test time: the seconds of the tests that reach each mutant's "
              "function (mutmut's stats run), summed over the mutants; a killed mutant stops at "
              "its first failing test, so a full run takes less than this over the workers "
              "(two on two cores) plus about two minutes of set-up."]
    if report["not_run"]:
        lines += ["", "Configured but without results in this run: "
                  + ", ".join(f"`{p}`" for p in report["not_run"]) + "."]
    lines += ["", "## Surviving mutants", ""]
    if report["survivors"]:
        lines += ["| module | function | mutant | change | verdict | disposition |",
                  "|---|---|---|---|---|---|"]
        for s in report["survivors"]:
            lines.append(f"| `{s['module']}` | `{s['function']}` | `{_short(s['name'])}` | "
                         f"{_change(s)} | {s['verdict']} | "
                         f"{_cell(s['disposition'] or '**unexplained**')} |")
    else:
        lines.append("None.")
    lines += ["", "## Survivors of earlier runs, now killed", "",
              "Survivors a test added for them now kills (or stops: timeout), by this run's "
              "verdict.", ""]
    if report["killed_notes"]:
        lines += ["| module | function | mutant | change | killed by |", "|---|---|---|---|---|"]
        for k in report["killed_notes"]:
            lines.append(f"| `{k['module']}` | `{k['function']}` | `{_short(k['name'])}` | "
                         f"{_change(k)} | {_cell(k['disposition'])} |")
    else:
        lines.append("None.")
    if report["pending_notes"]:
        lines += ["", f"{len(report['pending_notes'])} notes are about mutants this run did "
                  "not check."]
    if report["stale_notes"]:
        lines += ["", "## Stale notes (no such mutant in this run)", ""]
        for k in report["stale_notes"]:
            lines.append(f"- `{k['module']}` `{k['function']}`: {_change(k)}")
    return "\n".join(lines) + "\n"


def _count(report: dict, kind: str) -> int:
    def kind_of(disposition):
        if disposition is None:
            return "unexplained"
        return "unconfirmed" if disposition.startswith("**not confirmed**") else "explained"

    return sum(kind_of(s["disposition"]) == kind for s in report["survivors"])


def _pct(score: float | None) -> str:
    return "n/a" if score is None else f"{score:.1f} %"


def _short(name: str) -> str:
    return name.rpartition(".")[2].replace("ǁ", ".")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _change(entry: dict) -> str:
    def code(text):
        return f"`{_cell(text)}`" if text else "(nothing)"

    return f"{code(entry['minus'])} → {code(entry['plus'])}"


def main(argv: list[str] | None = None) -> int:
    """Write the Markdown report and the JSON record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--md", default=str(ROOT / "docs" / "mutation.md"))
    parser.add_argument("--json", default=str(ROOT / "docs" / "mutation.json"))
    parser.add_argument("--notes", default=str(NOTES))
    parser.add_argument("--project", default=str(ROOT),
                        help="the copy of the project mutmut ran in (its mutants/ and "
                             "pyproject.toml; default: this checkout)")
    parser.add_argument("--commit", default=None,
                        help="the commit that copy was made from, stated in the report")
    args = parser.parse_args(argv)
    project = Path(args.project).resolve()
    if not (project / "mutants").is_dir():
        print(f"no mutants/ in {project}: run `mutmut run` (or `make mutation`) first",
              file=sys.stderr)
        return 1
    notes = load_notes(Path(args.notes).resolve())
    md, js = Path(args.md).resolve(), Path(args.json).resolve()
    os.chdir(project)  # mutmut reads mutants/ from the working directory
    report = build(configured_modules(project / "pyproject.toml"), notes)
    report["commit"] = args.commit
    md.write_text(markdown(report))
    js.write_text(json.dumps(report, indent=2, ensure_ascii=False) + "\n")
    t = report["total"]
    print(f"mutation score {_pct(t['score'])}: {t['killed'] + t['timeout']} of {t['checked']} "
          f"checked mutants caught, {t['survived'] + t['no tests']} survived; {args.md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
