"""How every benchmark reports: its JSON record on stdout and, when asked, in a file."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def commit() -> str:
    """The checkout's HEAD, short (``unknown`` outside a git checkout): the commit a record
    was made at."""
    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                         capture_output=True, text=True, check=False)
    return out.stdout.strip() or "unknown"


def emit(record: dict, json_path: str | None) -> None:
    """Print ``record`` as JSON and write it to ``json_path`` when given."""
    text = json.dumps(record, indent=2)
    print(text)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(text + "\n")
