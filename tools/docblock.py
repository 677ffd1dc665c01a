"""The generated blocks of the docs: a block between two marker lines that only a script writes."""

from __future__ import annotations

import argparse
from pathlib import Path


def markers(script: str, name: str) -> tuple[str, str]:
    """The begin and end marker lines of block ``name``, written by ``script``."""
    return f"<!-- {name}:begin ({script} writes this block) -->", f"<!-- {name}:end -->"


def replace_block(path: Path, begin: str, end: str, text: str) -> None:
    """Put ``text`` between the markers in the file at ``path`` (both markers must be there)."""
    doc = path.read_text()
    if begin not in doc or end not in doc:
        raise SystemExit(f"{path}: the markers {begin!r} and {end!r} are missing")
    path.write_text(doc[:doc.index(begin)] + begin + "\n" + text + "\n" + doc[doc.index(end):])


def main(argv, description: str, path: Path, begin: str, end: str, tables) -> int:
    """The command line of a table script: write the block of ``tables()`` into ``path``, or ``--print`` it."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--print", action="store_true", help=f"print the tables, do not write {path.name}")
    args = ap.parse_args(argv)
    text = tables()
    if args.print:
        print(text)
        return 0
    replace_block(path, begin, end, text)
    print(f"{path}: tables written")
    return 0
