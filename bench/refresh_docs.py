"""The docs' measured tables and quoted figures, rendered again after new records.

Usage::

    .venv/bin/python bench/refresh_docs.py HEAD    # after benches rewrote their records

``tests/test_docs.py`` (``TABLES``: each table of ``docs/`` as its bench's ``--table``
renders it) and ``tests/test_doc_figures.py`` (``DOC_FIGURES``: each phrase of prose and the
record fields that give its figures) hold the docs to the committed records, and so are the
list of what a new record moves. ``refresh_docs.py REV`` renders every table and phrase twice, in a
detached worktree of ``REV`` (its code and records: what the docs say now) and in this tree
(its records), and replaces in the docs each old rendering by the new one: a table
paragraph by paragraph, a phrase wherever the prose wraps it. It prints what it replaced and
what it could not find (a doc edited since ``REV``; exit status 1), and writes each doc
whole, atomically. Prose around the figures that the new records make wrong (a sentence
that reads "fewer" where there are now more) is still the writer's to read.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from spinal_hw.fsutil import atomic_file

ROOT = Path(__file__).resolve().parents[1]


def renderings(root: Path) -> dict:
    """Every table and phrase of the tests' registries rendered from ``root``'s records
    (``None`` where rendering fails: a record without the field)."""
    saved = list(sys.path)
    sys.path[:0] = [str(root / sub) for sub in ("", "bench", "tests")]
    try:
        import test_doc_figures
        import test_docs
    finally:
        sys.path[:] = saved

    from spinal_hw.errors import SpinalError

    out: dict = {"tables": [], "figures": []}
    for doc, command, render in test_docs.TABLES:
        try:
            out["tables"].append([f"docs/{doc}", command, render()])
        except (OSError, KeyError, TypeError, ValueError, SpinalError):
            out["tables"].append([f"docs/{doc}", command, None])
    records = test_doc_figures.load_records()
    seen: dict[str, int] = {}
    for figure in test_doc_figures.DOC_FIGURES:
        n = seen[figure.name] = seen.get(figure.name, -1) + 1
        try:
            text = figure.phrase.format(**figure.values(records))
        except (KeyError, TypeError, ValueError, IndexError, ZeroDivisionError, SpinalError):
            text = None
        out["figures"].append([f"{figure.name} #{n}", figure.doc, text])
    return out


def replace_table(text: str, old: str, new: str) -> tuple[str, list[str]]:
    """``text`` with each paragraph of the rendering ``old`` replaced by ``new``'s; returns
    the text and the first lines of the old paragraphs not found."""
    missing = []
    for before, after in zip(old.strip("\n").split("\n\n"), new.strip("\n").split("\n\n"),
                             strict=False):
        if before == after:
            continue
        if before in text:
            text = text.replace(before, after)
        else:
            missing.append(before.split("\n", 1)[0])
    return text, missing


def replace_phrase(text: str, old: str, new: str) -> tuple[str, int]:
    """``text`` with the phrase ``old``, wherever its words are wrapped, replaced by
    ``new``; returns the text and the number of places."""
    pattern = r"\s+".join(re.escape(word) for word in old.split())
    return re.subn(pattern, lambda _: new, text)


def _dump(root: Path, out: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(root)}
    subprocess.run([sys.executable, str(Path(__file__).resolve()), "--dump", str(out),
                    "--root", str(root)], cwd=root, env=env, check=True)


def refresh(rev: str, root: Path = ROOT) -> int:
    """Replace in ``root``'s docs what ``rev``'s records rendered by what ``root``'s render;
    returns the exit status (1 if anything was not found)."""
    with tempfile.TemporaryDirectory(prefix="docs-") as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", "-q",
                        str(base), rev], check=True)
        try:
            _dump(base, Path(tmp) / "old.json")
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force",
                            str(base)], check=True)
        _dump(root, Path(tmp) / "new.json")
        old = json.loads((Path(tmp) / "old.json").read_text())
        new = json.loads((Path(tmp) / "new.json").read_text())
    originals: dict[str, str] = {}
    docs: dict[str, str] = {}
    problems = []

    def text_of(doc: str) -> str:
        if doc not in docs:
            originals[doc] = docs[doc] = (root / doc).read_text()
        return docs[doc]

    for (doc, command, before), (_, _, after) in zip(old["tables"], new["tables"],
                                                     strict=True):
        if before is None or after is None:
            which = "old" if before is None else "new"
            problems.append(f"{command}: renders nothing from the {which} records")
            continue
        docs[doc], missing = replace_table(text_of(doc), before, after)
        problems += [f"{doc}: {command}: not found: {line!r}" for line in missing]
    now = {name: (doc, text) for name, doc, text in new["figures"]}
    for name, doc, before in old["figures"]:
        after = now.get(name, (doc, None))[1]
        if before is None or after is None or before == after:
            continue
        docs[doc], places = replace_phrase(text_of(doc), before, after)
        if not places:
            problems.append(f"{doc}: {name}: not found: {before!r}")
    for doc, text in docs.items():
        if text != originals[doc]:
            atomic_file(root / doc, lambda tmp, text=text: tmp.write_text(text))
            print(f"rewrote {doc}")
    for line in problems:
        print(line, file=sys.stderr)
    return 1 if problems else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rev", nargs="?", metavar="REV",
                        help="the revision whose records the docs quote now (e.g. HEAD)")
    parser.add_argument("--dump", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--root", type=Path, default=ROOT, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.dump:
        args.dump.write_text(json.dumps(renderings(args.root.resolve())))
        return
    if not args.rev:
        parser.error("give REV, the revision whose records the docs quote now")
    raise SystemExit(refresh(args.rev))


if __name__ == "__main__":
    main()
