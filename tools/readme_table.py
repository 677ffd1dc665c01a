"""Regenerate the README's table of the main job: run ``dtrs compare`` from this checkout and write what it
prints into README.md between the markers, stamped with the commit that made it.

    nice -n 10 python tools/readme_table.py            # the default job, as `dtrs compare` runs it
    python tools/readme_table.py --out out/compare     # reuse the finished runs there (a rerun is quick)
    python tools/readme_table.py --check               # fail if the package code changed since the table

The table is never edited by hand: this script is the only writer of the block. A checkout with
uncommitted changes to the package code is stamped as such.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

import docblock

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BEGIN, END = docblock.markers("tools/readme_table.py", "compare-table")
PACKAGES = ("cases", "dem", "fem", "compare", "pyproject.toml")


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def stamp() -> str:
    """The commit of this checkout, and whether the package code differs from it."""
    commit = git("rev-parse", "--short=12", "HEAD")
    dirty = git("status", "--porcelain", "--", *PACKAGES)
    return commit + (" with uncommitted changes" if dirty else "")


def code_state() -> tuple[str, str]:
    """The package code's committed tree and its uncommitted change, to tell whether the code moved while the
    job ran (a commit of docs alone does not)."""
    return git("ls-tree", "-r", "HEAD", "--", *PACKAGES), git("diff", "HEAD", "--", *PACKAGES)


def run_compare(out: str, extra: list[str]) -> tuple[int, str]:
    """``dtrs compare`` of this checkout (PYTHONPATH points at it), its exit status and what it printed."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-m", "compare.cli", "compare", "--out", out, "--quiet", *extra],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    if proc.returncode not in (0, 1):      # 1: the job ran and reports failed runs in its table
        raise SystemExit(f"dtrs compare exited {proc.returncode}:\n{proc.stderr}")
    return proc.returncode, proc.stdout.rstrip()


def block(text: str, commit: str, wall_s: float, argv: list[str]) -> str:
    when = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = " ".join(["dtrs compare", *argv])
    return (f"`{cmd}` at commit `{commit}`, {when}, {os.cpu_count()} cores ({platform.machine()}), "
             f"{wall_s / 60:.0f} min of wall time with the runs it did not find finished:\n\n"
             f"```text\n{text}\n```")


def check(inside: str) -> int:
    """0 if the block was made by a commit whose package code is HEAD's (docs may have moved since), else 1."""
    found = re.search(r"at commit `([0-9a-f]{7,40})`", inside)
    if found is None:
        print("README.md: the table names no commit")
        return 1
    changed = git("diff", "--stat", found.group(1), "HEAD", "--", *PACKAGES)
    print(f"README.md: table of {found.group(1)}; "
          + ("the package code has changed since:\n" + changed if changed else "the package code is HEAD's"))
    return 1 if changed else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/compare", help="the job's output folder (default out/compare)")
    ap.add_argument("--check", action="store_true", help="only check that the table's commit has HEAD's package code")
    args, extra = ap.parse_known_args(argv)
    readme = README.read_text()
    if BEGIN not in readme or END not in readme:
        raise SystemExit(f"{README}: the markers {BEGIN!r} and {END!r} are missing")
    if args.check:
        return check(readme[readme.index(BEGIN):readme.index(END)])
    commit, before = stamp(), code_state()
    t0 = dt.datetime.now()
    code, text = run_compare(args.out, extra)
    wall = (dt.datetime.now() - t0).total_seconds()
    if code_state() != before:
        commit += ", the package code edited while it ran"
    docblock.replace_block(README, BEGIN, END, block(text, commit, wall, extra))   # README as it is now
    print(f"README.md: table of commit {commit} written ({wall:.0f} s)"
          + ("; the job reported failed runs" if code else ""))
    return code


if __name__ == "__main__":
    sys.exit(main())
