"""The README's ten-minute tutorial, run: every command of the ``sh`` blocks of its "Ten
minutes" section in order, in a fresh folder, and what each printed against the output the
README shows after its block.

::

    python bench/tutorial.py              # run it with empty caches, record, compare
    python bench/tutorial.py --check      # run and compare, record nothing (exit 1 if not)
    python bench/tutorial.py --check --warm   # the same on this machine's caches (1 min)
    python bench/tutorial.py --compare    # the committed record against the README, no run

The record (``bench/results/tutorial.json``) holds each command and its printed lines;
``tests/test_docs.py`` holds the README's commands and outputs to it, so an edited command or
a shown output the record does not print fails there until the tutorial is run again.

A shown output matches when its lines appear in the printed ones in order (a step shows the
lines worth reading; a line ``...`` marks lines left out, and ``...`` within a line any text
left out there), indentation aside, after two normalisations (:func:`normalise`): the run's
own folder is written ``...`` (the README shows ``.../size``), and a wall time at the end of
a line (``, 95.0 s``, the synthesis's, with ``(cached)`` after it when it was) is ``, N s``.
Everything else, losses, agreements, cycles, LUTs and energies included, must be equal to
the character.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _record import commit, emit

from spinal_hw.paths import CACHE_ENV, CACHES

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RECORD = ROOT / "bench" / "results" / "tutorial.json"
SECTION = "## Ten minutes"
_WALL_TIME = re.compile(r", \d+(?:\.\d+)? s(?: \(cached\))?$")


def steps(readme: str) -> list[dict]:
    """The tutorial's steps: ``command`` (a line of an ``sh`` block) and ``shown`` (the
    lines of the output block right after the block, held to its last command's output;
    ``None`` when there is none)."""
    start = readme.index(SECTION)
    end = readme.find("\n## ", start + len(SECTION))
    lines = readme[start:end if end >= 0 else len(readme)].split("\n")
    out: list[dict] = []
    i = 0
    while i < len(lines):
        if lines[i].strip() != "```sh":
            i += 1
            continue
        block, i = _block(lines, i + 1)
        commands = [{"command": line, "shown": None} for line in block if line.strip()]
        j = i
        while j < len(lines) and not lines[j].strip():
            j += 1
        if j < len(lines) and lines[j].strip() == "```":
            commands[-1]["shown"], i = _block(lines, j + 1)
        out += commands
    return out


def _block(lines: list[str], i: int) -> tuple[list[str], int]:
    """The lines of a fenced block starting at ``i`` (its indentation removed), and the
    index after its closing fence."""
    body = []
    while lines[i].strip() != "```":
        body.append(lines[i])
        i += 1
    indent = min((len(x) - len(x.lstrip()) for x in body if x.strip()), default=0)
    return [x[indent:].rstrip() for x in body], i + 1


def normalise(line: str, workdir: str | None = None) -> str:
    """``line`` with the run's folder as ``...`` and a trailing wall time as ``N s``."""
    if workdir:
        line = line.replace(workdir, "...")
    return _WALL_TIME.sub(", N s", line.rstrip())


def _pattern(line: str) -> re.Pattern:
    """A shown line as a pattern: ``...`` inside it stands for any text (the README's
    ``accumulate 0.146, ...)``), and its indentation is not compared (a key-value listing
    aligns its keys to the longest of the lines it prints, which the README shows a few of)."""
    return re.compile(".*".join(re.escape(part) for part in normalise(line).strip().split("...")))


def first_unmatched(shown: list[str], printed: list[str]) -> str | None:
    """The first line of ``shown`` not found, in order, among ``printed`` (both
    normalised), or ``None`` when every line is there."""
    at = 0
    for line in shown:
        if line.strip() == "...":
            continue
        want = _pattern(line)
        while at < len(printed) and not want.fullmatch(normalise(printed[at]).strip()):
            at += 1
        if at == len(printed):
            return line
        at += 1
    return None


def run(readme: str, warm: bool = False) -> dict:
    """Run every step in a fresh folder; the record. Its caches are empty there too, as a
    new user's are, so that the seconds are a first run's (``warm``: the caches this
    process is given, for a quick check of the outputs alone)."""
    exe = Path(sys.executable).with_name("spinal-hw")
    record: dict = {"commit": commit(), "cold": not warm, "steps": []}
    with tempfile.TemporaryDirectory(prefix="spinal-tutorial-") as work:
        env = dict(os.environ)
        if not warm:
            for spec in CACHES.values():
                env.pop(spec.env or "", None)
            env[CACHE_ENV] = str(Path(work) / ".caches")
        for step in steps(readme):
            argv = shlex.split(step["command"])
            if argv[0] != "spinal-hw":
                raise ValueError(f"README.md: a tutorial step runs spinal-hw, not {argv[0]}")
            print(f"$ {step['command']}", file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            proc = subprocess.run([str(exe), *argv[1:]], cwd=work, env=env,
                                  capture_output=True, text=True, check=False)
            seconds = round(time.perf_counter() - t0, 1)
            # The wall times stay as printed (the README quotes the synthesis's); the
            # comparison normalises them.
            printed = [x.replace(work, "...").rstrip() for x in proc.stdout.splitlines()]
            record["steps"].append({"command": step["command"], "status": proc.returncode,
                                    "seconds": seconds, "printed": printed})
            if proc.returncode != 0:
                raise SystemExit(f"{step['command']}: exit {proc.returncode}: "
                                 f"{proc.stderr.strip().splitlines()[-1:]}")
    return record


def compare(readme: str, record: dict) -> list[str]:
    """What in the README's tutorial the record does not show: one line per problem."""
    problems = []
    ran = [s["command"] for s in record["steps"]]
    wanted = steps(readme)
    if ran != [s["command"] for s in wanted]:
        problems.append(f"the record ran {ran}, the README's commands are "
                        f"{[s['command'] for s in wanted]}")
        return problems
    for step, done in zip(wanted, record["steps"], strict=True):
        if done["status"] != 0:
            problems.append(f"{step['command']}: exit {done['status']}")
        if step["shown"] is None:
            continue
        missing = first_unmatched(step["shown"], done["printed"])
        if missing is not None:
            problems.append(f"{step['command']}: README shows {missing!r}, not printed")
    return problems


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    what = p.add_mutually_exclusive_group()
    what.add_argument("--check", action="store_true", help="run and compare, record nothing")
    what.add_argument("--compare", action="store_true",
                      help="the committed record against the README, no run")
    p.add_argument("--warm", action="store_true",
                   help="use this process's caches, not empty ones (quick, seconds not a first "
                        "run's)")
    p.add_argument("--json", default=str(RECORD), help="the record (default %(default)s)")
    args = p.parse_args()
    if args.warm and not args.check:
        p.error("--warm runs are for --check: the record's seconds are a first run's")
    readme = README.read_text()
    if args.compare:
        record = json.loads(Path(args.json).read_text())
    else:
        record = run(readme, warm=args.warm)
        if not args.check:
            emit(record, args.json)
    problems = compare(readme, record)
    for line in problems:
        print(f"tutorial: {line}", file=sys.stderr)
    print(f"tutorial: {len(record['steps'])} steps, "
          f"{'every shown output printed' if not problems else f'{len(problems)} differ'}",
          file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
