"""The benchmarks' JSON files that keep every run: {"runs": [row, ...]}, a new row appended atomically.

Imported by the scripts in this folder (``python bench/NAME.py`` puts it on the path)."""

from __future__ import annotations

import json
from pathlib import Path

from cases import atomic_write_text


def append_run(path, row: dict, keep=None) -> dict:
    """Append ``row`` to the file's runs (a missing file starts empty) and write it through a temporary file;
    ``keep(old_row)`` False drops an old row first (a rerun replacing its own). Returns the document."""
    out = Path(path)
    doc = json.loads(out.read_text()) if out.is_file() else {"runs": []}
    if keep is not None:
        doc["runs"] = [r for r in doc["runs"] if keep(r)]
    doc["runs"].append(row)
    atomic_write_text(out, json.dumps(doc, indent=1))
    return doc
