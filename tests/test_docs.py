"""The docs' generated blocks are what their scripts write now: a number in docs/speed.md or docs/validation.md
comes from bench/*.json or a shipped parameter file, never from a hand edit (rerun the script after the JSON or
the file changes)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ROOT / "tools"


def tool(name: str):
    sys.path.insert(0, str(TOOLS))
    try:
        spec = importlib.util.spec_from_file_location(f"tools_{name}", TOOLS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(TOOLS))


@pytest.mark.parametrize("name", ["speed_tables", "validation_tables"])
def test_generated_block_is_current(name):
    t = tool(name)
    doc = t.DOC.read_text()
    assert t.BEGIN in doc and t.END in doc, f"{t.DOC}: the markers of {name} are missing"
    block = doc[doc.index(t.BEGIN) + len(t.BEGIN):doc.index(t.END)].strip("\n")
    assert block == t.tables(), f"{t.DOC.name} is not what tools/{name}.py writes now: run it"


def test_readme_table_names_a_commit():
    t = tool("readme_table")
    readme = t.README.read_text()
    inside = readme[readme.index(t.BEGIN):readme.index(t.END)]
    assert "at commit `" in inside and "cross-check of" in inside, "README.md: run tools/readme_table.py"
