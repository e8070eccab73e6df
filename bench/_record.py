"""How every benchmark reports: its JSON record on stdout and, when asked, in a file."""

from __future__ import annotations

import json
from pathlib import Path


def emit(record: dict, json_path: str | None) -> None:
    """Print ``record`` as JSON and write it to ``json_path`` when given."""
    text = json.dumps(record, indent=2)
    print(text)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(text + "\n")
