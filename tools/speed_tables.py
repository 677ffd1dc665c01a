"""Write docs/speed.md's tables from the benchmarks' JSON (bench/*.json), so its numbers are the files'.

    python tools/speed_tables.py          # rewrite the block between the markers in docs/speed.md
    python tools/speed_tables.py --print  # print the tables only

Each table names the JSON it was read from and the date the benchmark wrote into it. To update a number,
rerun its benchmark (docs/speed.md says how) and then this script; never edit the block by hand.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import docblock

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "speed.md"
BEGIN, END = docblock.markers("tools/speed_tables.py", "speed-tables")


def load(name: str) -> dict:
    return json.loads((ROOT / "bench" / name).read_text())


def table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def dem_bend() -> list[str]:
    d = load("dem_bend.json")
    rows = [[s["resolution"], s["threads"], s["runs"], f"{s['median_wall_s']:.1f}",
             f"{s['min_wall_s']:.1f} - {s['max_wall_s']:.1f}", "-" if s["target_s"] is None else f"{s['target_s']:g}",
             {True: "met", False: "missed", None: "-"}[s["target_met_on_median"]]] for s in d["summary"]]
    case = d["rows"][0]["case"]
    return [f"**DEM bend of `{case}`** (`bench/dem_bend.py`, `bench/dem_bend.json`, {d['date_utc']}, "
            f"{d['machine']['cpus']} cores): wall time after JIT, median of the repeated runs.", ""] + table(
        ["level", "threads", "runs", "median wall (s)", "range (s)", "target (s)", "target"], rows)


def dem_step() -> list[str]:
    d = load("dem_kernels.json")
    rows = [[r["resolution"], r["threads"], f"{r['n_particles']:,}", f"{r['n_bonds']:,}",
             f"{1e6 * r['wall_s'] / r['steps']:.0f}", f"{r['bond_steps_per_s_median'] / 1e6:.1f}"] for r in d["rows"]]
    return [f"**DEM step** (`bench/dem_kernels.py`, `bench/dem_kernels.json`, {d['date_utc']}; best of "
            f"{d['rows'][0]['repeats']} x {d['rows'][0]['steps']} steps of the matrix bar, unbreakable):", ""] + table(
        ["level", "threads", "discs", "bonds", "us a step", "M bond-steps/s (median)"], rows)


def dem_ab(newest: int = 3) -> list[str]:
    """The newest ``newest`` step A/B files (bench/dem_ab*.json, by the date each wrote), the others named."""
    files = []
    for path in sorted((ROOT / "bench").glob("dem_ab*.json")):
        d = json.loads(path.read_text())
        if d.get("benchmark", "").startswith("dem step A/B"):
            files.append((d["date_utc"], path.name, d))
    files.sort(reverse=True)
    rows = []
    for date, name, d in files[:newest]:
        change = f"{d.get('base_commit', '?')} -> {d.get('this_commit', '?')}"
        la = d.get("loadavg_1_5_15_start")
        load = "?" if la is None else f"{la[0]:.1f}"
        for r in d["rows"]:
            rows.append([f"`{name}`", date[:16], change, r["case"], r["resolution"], r["threads"],
                         f"{min(r['base_us_per_step']):.1f}", f"{min(r['this_us_per_step']):.1f}",
                         f"{r['median_ratio_this_over_base']:.3f}", "yes" if r["states_equal"] else "NO",
                         load])
    older = ", ".join(f"`{name}`" for _, name, _ in files[newest:])
    return ["**DEM A/B of the newest kernel changes** (`bench/dem_ab.py`: blocks of steps of two checkouts "
            "interleaved in one process; this / base; `?` where the file predates the commit fields; on this 2-core "
            "machine a two-thread A/B above load 2 measures the scheduler more than the step):", ""] + table(
        ["file", "date (UTC)", "base -> this", "case", "level", "threads", "base us/step (best)",
         "this us/step (best)", "median ratio", "states equal", "load average"], rows) + (
        ["", f"Older A/B files: {older}."] if older else [])


def fem_bend() -> list[str]:
    d = load("fem_bench.json")
    rows = [[key, r["solver"], r["steps"], r["factorizations_all"], f"{r['wall_s']:.1f}",
             f"{r['solve_s_per_step']:.3f}", f"{r['trs_mpa']:.1f}"] for key, r in d["bend_runs"].items()]
    la = d["machine"]["load_average_start"][0]
    return [f"**FEM bend of `{d['case']}`** (`bench/fem_bench.py`, `bench/fem_bench.json`; "
            f"{d['machine']['cpus']} cores, load average {la:.1f} at the start):", ""] + table(
        ["level / backend", "solver", "steps", "factorisations", "wall (s)", "solve s a step", "TRS (MPa)"], rows)


def mesh() -> list[str]:
    d = load("mesh_bench.json")
    rows = [[r.get("case"), r.get("resolution", r.get("level")), r.get("mesher"), f"{r.get('wall_s', 0):.3f}",
             f"{r.get('triangles', 0):,}", f"{r.get('min_angle_deg', float('nan')):.1f}"] for r in d["rows"]]
    intro = "**Meshing** (`bench/mesh_bench.py`, `bench/mesh_bench.json`; the same input for both meshers):"
    return [intro, ""] + table(
        ["case", "level", "mesher", "wall (s)", "triangles", "min angle (deg)"], rows)


def diagnose() -> list[str]:
    if not (ROOT / "bench" / "diagnose_bench.json").is_file():
        return []
    d = load("diagnose_bench.json")
    rows = []
    for r in d["runs"]:
        runs = r.get("runs") or {}
        rows.append([r.get("date_utc", "-")[:16], r["solver"], r["cases"], r["screen"],
                     "empty" if r.get("store_was_empty") else "filled", runs.get("computed", "-"),
                     runs.get("reused", "-"), f"{r['wall_s']:.0f}", f"{r['cpu_s']:.0f}" if "cpu_s" in r else "-",
                     f"{r['load_average_start'][0]:.1f} / {r['load_average_end'][0]:.1f}", r["target_s"]])
    return ["**`dtrs diagnose`** (`bench/diagnose_bench.py`, `bench/diagnose_bench.json`; whole catalogue, coarse, "
            "runs in one process; the target is for 12 cases on 2 cores):", ""] + table(
        ["date (UTC)", "solver", "cases", "screen", "store", "runs computed", "runs reused", "wall (s)",
         "CPU (s)", "load average start / end", "target (s)"], rows)


def compare_paper() -> list[str]:
    path = ROOT / "bench" / "compare_paper.json"
    if not path.is_file() or "passes" not in json.loads(path.read_text()):
        return []
    d = load("compare_paper.json")
    rows = []
    for p in d["passes"]:
        comp = sum(v["computed"] for v in p["solvers"].values())
        reused = sum(v["reused"] for v in p["solvers"].values())
        rows.append([p["pass"], p["store_finished_before"], comp, reused, f"{p['stages']['total_s']:.1f}",
                     f"{p['cpu_s']['total_s']:.1f}"])
    if d.get("cli_rerun"):
        c = d["cli_rerun"]
        rows.append(["full store, `dtrs compare` in a fresh process", "-", "-", "-", f"{c['wall_s']:.1f}",
                     f"{c['cpu_s']:.1f}"])
    return [f"**`dtrs compare paper`** (`bench/compare_paper.py`, `bench/compare_paper.json`, {d['utc']}, commit "
            f"{(d.get('commit') or '?')[:7]}; {d['resolution']}, solvers {', '.join(d['solvers'])}, "
            f"{d['layout_seeds']} layout seeds, {d['workers']} workers, {d['cpus']} cores; targets: "
            f"{d['targets']['empty_store_s'] / 60:.0f} min from an empty store, {d['targets']['full_store_s']} s "
            "with a full one):", ""] + table(
        ["pass", "finished runs in the store before", "computed", "reused", "wall (s)", "CPU (s)"], rows)


def tables() -> str:
    parts = [p for p in (dem_bend(), dem_step(), dem_ab(), fem_bend(), mesh(), compare_paper(), diagnose()) if p]
    return "\n\n".join("\n".join(p) for p in parts)


def main(argv=None) -> int:
    return docblock.main(argv, __doc__.splitlines()[0], DOC, BEGIN, END, tables)


if __name__ == "__main__":
    sys.exit(main())
