"""The ``dtrs`` command line: a thin shell over library functions.

    dtrs cases                      the catalogue: count, concentration, L_total per case
    dtrs cases show CASE|SPEC       derived numbers of one layout; --plot draws it
    dtrs measured [FILE]            validate and print a measured-data CSV
    dtrs run CASE|SPEC --solver S   one virtual test; result.json and VTK in --out
    dtrs sweep SERIES|CASE...       many runs on dask.distributed, resumable
    dtrs calibrate SOLVER --out F   run a solver's calibration, write its parameter file
    dtrs compare [CASE]             DEM and FEM on one case and the matrix, beside the paper
                                    (and on the grit-shear tests of Table 3, over orientation)
    dtrs compare SERIES|paper ...   the paper's series in both solvers: D_TRS trends, a verdict
                                    per claim, report.md / report.html / agreement.json
    dtrs store ls|gc                the result store of both solvers: list, delete stale runs
    dtrs grit                       DEM and FEM grit shear at H = 230/280 um over orientation
    dtrs diagnose MEASURED.csv      what the model gets wrong, its cause, the gain (compare/diagnose)

Every subcommand takes --help; --json prints machine-readable output.
A bad case name, spec or file exits with status 2 and a message that names
what is wrong and what is allowed; a run that fails (instability, no
convergence) exits with status 1. DTRS_DEBUG=1 shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from cases import CASES, SERIES, CasesError, get_layout
from cases.measured import load_measured, lookup, paper_lab, paper_pfc2d


def _fmt(value, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


# ------------------------------------------------------------------- cases
def cmd_cases_list(args) -> int:
    names = SERIES[args.series] if args.series else list(CASES)
    pfc = paper_pfc2d()
    rows = []
    for name in names:
        s = get_layout(name).summary()
        paper_l = lookup(pfc, name, "l_total_mm")
        s.update(series=CASES[name].series, description=CASES[name].description,
                 paper_l_total_mm=paper_l.value if paper_l else None)
        rows.append(s)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'case':18s} {'series':13s} {'count':>5s} {'conc %':>7s} {'L_total':>8s} {'N pi d':>7s} "
          f"{'paper':>6s}  description")
    for r in rows:
        print(f"{r['name']:18s} {r['series']:13s} {r['count']:5d} {r['concentration_pct']:7.1f} "
              f"{r['l_total_mm']:8.1f} {r['l_total_circle_mm']:7.1f} {_fmt(r['paper_l_total_mm'], '.0f'):>6s}  "
              f"{r['description']}")
    print("\nL_total: hexagon perimeters 2 sqrt(3) d (mm); 'N pi d' the circle convention the paper's "
          "figures ('paper') are close to.\nSeries: " + ", ".join(f"{k} ({len(v)})" for k, v in SERIES.items()))
    return 0


def cmd_cases_show(args) -> int:
    layout = get_layout(args.case)
    s = layout.summary()
    if args.plot:
        from cases.plot import plot_layout

        plot_layout(layout, args.plot)
        s["plot"] = args.plot
    if args.json:
        print(json.dumps(s, indent=1))
        return 0
    sp = layout.specimen
    print(f"case      {layout.name or '-'}")
    print(f"spec      {layout.spec}")
    print(f"specimen  {sp.length_mm:g} x {sp.height_mm:g} mm, span {sp.span_mm:g} mm, pin radius "
          f"{sp.pin_radius_mm:g} mm, thickness {sp.thickness_mm:g} mm (3D conversion)")
    print(f"grains    {s['count']}  " + ", ".join(f"{k} um x {v}" for k, v in s["sizes_um"].items()))
    print(f"concentration_pct        {s['concentration_pct']:.2f}  (100 % = 25 vol %)")
    print(f"area_fraction            {s['area_fraction']:.4f}")
    print(f"l_total_mm               {s['l_total_mm']:.1f}  (hexagon perimeter; N pi d = {s['l_total_circle_mm']:.1f})")
    print(f"tensile_face_distance_mm {_fmt(s['tensile_face_distance_mm'], '.3f')}  (centre of the grain nearest y = 0)")
    print(f"nearest neighbour (mm)   mean {_fmt(s['nearest_neighbour_mean_mm'], '.3f')}, "
          f"min {_fmt(s['nearest_neighbour_min_mm'], '.3f')}")
    if args.plot:
        print(f"plot      {args.plot}")
    return 0


# ---------------------------------------------------------------- measured
def cmd_measured(args) -> int:
    import warnings

    with warnings.catch_warnings(record=True) as caught:     # a second mean of one case: said, not fatal
        warnings.simplefilter("always")
        rows = load_measured(args.file) if args.file else paper_lab()
    for w in caught:
        print(f"dtrs: warning: {w.message}", file=sys.stderr)
    if args.json:
        print(json.dumps([dict(case=r.case, quantity=r.quantity, value=r.value, std=r.std, n=r.n, note=r.note)
                          for r in rows], indent=1))
        return 0
    print(f"{'case':28s} {'quantity':22s} {'value':>9s} {'std':>7s} {'n':>4s}  note")
    for r in rows:
        print(f"{r.case:28s} {r.quantity:22s} {r.value:9.4g} {_fmt(r.std, '.3g'):>7s} {_fmt(r.n, 'd'):>4s}  {r.note}")
    print(f"\n{len(rows)} rows, all valid ({args.file or 'the paper lab data shipped with dtrs'})"
          + (f"; {len(caught)} warning(s) on stderr" if caught else ""))
    return 0


# --------------------------------------------------------------------- run
def _solver_options(command: str, args, chosen) -> dict:
    """The keyword arguments the chosen solvers make of their own options of ``command`` (each solver
    declares and checks its own: compare.solvers); an option of a solver not chosen is refused."""
    from .solvers import solver_api

    for name, actions in args.solver_actions.items():
        given = [a.option_strings[0] for a in actions if getattr(args, a.dest) != a.default]
        if name not in chosen and given:
            raise ValueError(f"{' / '.join(given)}: {name.upper()} options; solver = "
                             f"{', '.join(map(repr, chosen))} does not take them (allowed with {name!r})")
    options = {}
    for name in chosen:
        options.update(solver_api(name).cli_options(command, args))
    return options


def _add_solver_options(command: str, parser: argparse.ArgumentParser) -> None:
    """Each solver's own options of ``command``, declared by the solver, in a group of their own."""
    from .solvers import SOLVERS, solver_api

    actions = {name: solver_api(name).add_cli_options(command, parser.add_argument_group(f"{name} options"))
               for name in SOLVERS}
    parser.set_defaults(solver_actions=actions)


def cmd_run(args) -> int:
    from .runner import run_case

    _solver_options("run", args, [args.solver])

    out = args.out
    rec, reused = run_case(args.case, args.solver, test=args.test, resolution=args.resolution, seed=args.seed,
                           params=args.params, out_dir=out, force=args.force, progress=not args.quiet,
                           vtk=not args.no_vtk)
    if args.json:
        print(rec.to_json())
        return 0
    what = "reused the finished result in" if reused else "wrote"
    print(f"{rec.solver} {rec.test} of {rec.case} ({rec.resolution}): {what} {out}/result.json")
    for name, unit in (("trs_mpa", "MPa"), ("peak_force_n", "N"), ("stiffness_n_per_mm", "N/mm"),
                       ("ucs_mpa", "MPa"), ("e_gpa", "GPa"), ("critical_force_n", "N"), ("wall_s", "s")):
        value = getattr(rec, name)
        if value is not None:
            print(f"  {name:20s} {value:10.4g} {unit}")
    if rec.stiffness_definition:
        print(f"  stiffness from       {rec.stiffness_definition}")
    print(f"  debonded grains      {len(rec.debonded_grains)}; crack path {len(rec.crack_path_mm)} points")
    return 0


def cmd_sweep(args) -> int:
    from .sweep import sweep

    _out_folder(args)
    items = sweep(args.cases, args.solver, args.out, test=args.test, resolution=args.resolution,
                  seeds=tuple(args.seed), workers=args.workers, scheduler=args.scheduler, force=args.force,
                  progress=not args.quiet)
    if args.json:
        from dataclasses import asdict

        print(json.dumps([asdict(it) for it in items], indent=1))
    else:
        print(f"{'solver':6s} {'case':20s} {'seed':>4s} {'status':7s} {'TRS MPa':>8s} {'K N/mm':>9s} {'wall s':>7s}")
        for it in items:
            print(f"{it.solver:6s} {it.case:20s} {it.seed:4d} {it.status:7s} {_fmt(it.trs_mpa):>8s} "
                  f"{_fmt(it.stiffness_n_per_mm, '.0f'):>9s} {_fmt(it.wall_s):>7s}"
                  + (f"  {it.error}" if it.error else ""))
    return 1 if any(it.status == "failed" for it in items) else 0


def _is_series_request(args) -> bool:
    """A series compare: a series name or 'paper', several names, --layout-seeds, or a drawn layout kind
    without a seed; else today's one-case cross-check."""
    from cases import parse_spec

    from .series import PAPER_SERIES, RANDOM_KINDS

    if len(args.case) != 1 or args.layout_seeds is not None:
        return True
    name = args.case[0]
    if name == "paper" or name in PAPER_SERIES:
        return True
    if ":" in name:
        spec = parse_spec(name)
        return spec.kind in RANDOM_KINDS and "seed" not in spec.params
    return False


def cmd_compare_series(args, solvers, packings) -> int:
    from .report import summary_table, write_report, write_results_md
    from .series import expand, run_series
    from .store import store_root

    layout_seeds = 3 if args.layout_seeds is None else args.layout_seeds
    expand(args.case, layout_seeds=layout_seeds, packings=packings)   # bad names fail here, before any run
    params = {}
    for item in args.params or ():
        name, eq, path = item.partition("=")
        if not eq or name not in solvers or not path:
            raise ValueError(f"--params {item!r}: allowed SOLVER=FILE with SOLVER one of {list(solvers)}")
        if not os.path.isfile(path):
            raise ValueError(f"--params {item!r}: no such file {path!r}")
        params[name] = path
    res = run_series(args.case, solvers=solvers, resolution=args.resolution, out=args.out,
                     layout_seeds=layout_seeds, packings=packings, workers=args.workers, scheduler=args.scheduler,
                     force=args.force, progress=not args.quiet, compute=not args.stored_only, params=params)
    paths = write_report(res, args.out)
    agr = json.loads(paths["agreement"].read_text())
    if args.results_md:
        command = ("PYTHONPATH=$PWD python -m compare.cli compare " + " ".join(args.case)
                   + "".join(f" --params {s}={p}" for s, p in params.items())
                   + f" --resolution {args.resolution} --layout-seeds {layout_seeds}"
                   + (f" --packings {packings}" if "dem" in solvers else "")
                   + "".join(f" --solver {s}" for s in (args.solver or ())) + f" --out {args.out}"
                   + f" --results-md {args.results_md}")
        write_results_md(agr, {k: v for k, v in paths.items() if k not in ("agreement", "md", "html")},
                         args.results_md, args.out, command=command)
    if args.json:
        print(json.dumps(agr, indent=1))
    else:
        print(summary_table(agr))
        print(f"\nreport: {paths['md']}, {paths['html']}, {paths['agreement']}"
              + (f"; {args.results_md}" if args.results_md else "") + f"; runs in the store {store_root(args.out)}")
    return 1 if agr["failures"] else 0


def cmd_compare(args) -> int:
    from .crosscheck import crosscheck, format_crosscheck

    _out_folder(args)
    solvers = tuple(args.solver or ("dem", "fem"))
    options = _solver_options("compare", args, solvers)
    packings = len(options.get("seeds", (0,)))
    if not args.case:
        args.case = ["verify-30-40-c50"]
    if _is_series_request(args):
        return cmd_compare_series(args, solvers, packings)
    if args.results_md or args.scheduler or args.force or args.stored_only or args.params:
        raise ValueError("--results-md / --scheduler / --force / --stored-only / --params: series options (a series "
                         "name, 'paper', several cases or --layout-seeds); the one-case cross-check does not take them")
    args.case = args.case[0]
    c = crosscheck(args.case, resolution=args.resolution, out_root=args.out, solvers=solvers,
                   workers=args.workers, progress=not args.quiet, **options)
    g = None
    if args.grit:
        from .grit import grit_check

        g = grit_check(solvers=solvers, resolution=args.resolution, out_root=os.path.join(args.out, "grit"),
                       workers=args.workers, progress=not args.quiet)
    if args.json:
        print(json.dumps({"bend": c.to_dict(), "grit": g.to_dict() if g else None}, indent=1))
    else:
        from .grit import format_grit
        from .sweep import case_dir_name

        print(format_crosscheck(c))
        if g is not None:
            print("\n" + format_grit(g))
        print(f"\nreport: {args.out}/{case_dir_name(args.case)}/crosscheck.json and crosscheck.png"
              + (f", {args.out}/grit/gritcheck.json and gritcheck.png" if g else "")
              + f"; runs (result.json, VTK) under {args.out}/dem and {args.out}/fem")
    return 1 if c.failures or (g and g.failures) else 0


def cmd_grit(args) -> int:
    from .grit import format_grit, grit_check

    _out_folder(args)
    g = grit_check(solvers=tuple(args.solver or ("dem", "fem")), resolution=args.resolution, out_root=args.out,
                   workers=args.workers, progress=not args.quiet)
    if args.json:
        print(json.dumps(g.to_dict(), indent=1))
    else:
        print(format_grit(g))
        print(f"\nreport: {args.out}/gritcheck.json and gritcheck.png")
    return 1 if g.failures else 0


def cmd_store(args) -> int:
    from dataclasses import asdict

    from .store import Store

    store = Store.at(args.out)
    if args.store_command == "ls":
        rows = store.entries()
    else:
        rows = store.gc(dry_run=args.dry_run, unfinished=args.unfinished)
    if args.json:
        print(json.dumps([asdict(e) for e in rows], indent=1))
        return 0
    print(f"store {store.root}")
    print(f"{'solver':6s} {'res':7s} {'seed':>4s} {'state':9s} {'TRS MPa':>8s} {'wall s':>7s} {'MB':>6s}  case")
    for e in rows:
        state = ("stale" if e.current is False else "finished" if e.finished else "unfinished")
        print(f"{e.solver:6s} {e.resolution:7s} {_fmt(e.seed, 'd'):>4s} {state:9s} {_fmt(e.trs_mpa):>8s} "
              f"{_fmt(e.wall_s):>7s} {e.bytes / 1e6:6.1f}  {e.case}")
    if args.store_command == "gc":
        print(f"{len(rows)} entries {'would be ' if args.dry_run else ''}deleted")
    else:
        print(f"{len(rows)} entries, {sum(e.bytes for e in rows) / 1e6:.1f} MB")
    return 0


def cmd_calibrate(args) -> int:
    from .solvers import solver_api

    extra = _solver_options("calibrate", args, [args.solver])
    report = solver_api(args.solver).calibrate(args.out, resolutions=tuple(args.resolution), progress=not args.quiet,
                                               **extra)
    if args.json:
        print(json.dumps(report, indent=1, default=str))
    else:
        print(f"{args.solver} calibration written to {args.out}")
        print(json.dumps(report, indent=1, default=str))
    return 0


# ------------------------------------------------------------------ parser
#: the most local worker processes a command may start: more than the cores only queue behind each other
MAX_WORKERS_PER_CORE = 4


def _workers(text: str) -> int:
    """``--workers N``: an integer 1 .. 4 x the cores (0 and negative numbers are refused, not read as 1)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed 1 .. "
                                         f"{MAX_WORKERS_PER_CORE * (os.cpu_count() or 1)}") from None
    top = MAX_WORKERS_PER_CORE * (os.cpu_count() or 1)
    if not 1 <= n <= top:
        raise argparse.ArgumentTypeError(f"{n}: allowed 1 .. {top} ({MAX_WORKERS_PER_CORE} x the "
                                         f"{os.cpu_count() or 1} cores of this machine)")
    return n


def _out_folder(args) -> None:
    """Refuse an --out that is (or lies under) a file, before any work."""
    from cases.outdir import check_out_dir

    check_out_dir(args.out)


#: commands that need no solver: their parser skips the solvers' own options, so that they start without
#: importing numba, scikit-fem and the solvers (about 0.8 s of CPU) and answer bad input in well under a second
SOLVERLESS_COMMANDS = ("cases", "measured", "sweep", "grit", "store")


def build_parser(solver_options: bool = True) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dtrs",
        description="Cross-check DEM and FEM models of metal-matrix diamond segments in three-point bending "
                    "against measured data.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p_cases = sub.add_parser("cases", help="the paper's case catalogue and any layout by spec",
                             description="List the catalogue (count, concentration, L_total per case), or show "
                                         "one case or spec string with 'dtrs cases show'.")
    p_cases.add_argument("--series", choices=list(SERIES), help="list only this series")
    p_cases.add_argument("--json", action="store_true", help="machine-readable output")
    p_cases.set_defaults(func=cmd_cases_list)
    cases_sub = p_cases.add_subparsers(dest="cases_command", metavar="show")
    p_show = cases_sub.add_parser(
        "show", help="derived numbers of one case or spec; --plot draws it",
        description="Print the derived numbers of a catalogue case or a spec string such as "
                    "'random:conc_pct=50,size_um=550,seed=3', 'rows:n_rows=4,size_um=550,count=90', "
                    "'uniform:conc_pct=50,size_um=550', 'mix:550=29,380=31,270=32,seed=1', 'file:grains.csv'.")
    p_show.add_argument("case", metavar="CASE|SPEC", help="catalogue name (see 'dtrs cases') or spec string")
    p_show.add_argument("--plot", metavar="OUT.png", help="draw the layout to scale with its pins")
    p_show.add_argument("--json", action="store_true", help="machine-readable output")
    p_show.set_defaults(func=cmd_cases_show)

    p_meas = sub.add_parser("measured", help="validate and print a measured-data CSV",
                            description="Validate a measured-data CSV (columns case, quantity, value, std, n, note) "
                                        "and print it; without FILE, the paper's lab data shipped with dtrs.")
    p_meas.add_argument("file", nargs="?", metavar="FILE", help="CSV file (default: the paper's lab data)")
    p_meas.add_argument("--json", action="store_true", help="machine-readable output")
    p_meas.set_defaults(func=cmd_measured)

    from cases.result import RESOLUTIONS, SOLVERS, TESTS

    p_run = sub.add_parser("run", help="run one virtual test with the DEM or the FEM",
                           description="Run a virtual test of a catalogue case or spec string. Writes result.json "
                                       "(the shared result record) and VTK files for ParaView into --out; rerunning "
                                       "with the same inputs reuses the finished result unless --force.")
    p_run.add_argument("case", metavar="CASE|SPEC", help="catalogue name (see 'dtrs cases') or spec string")
    p_run.add_argument("--solver", choices=SOLVERS, required=True, help="which model")
    p_run.add_argument("--test", choices=TESTS, default="bend", help="virtual test (default: bend)")
    p_run.add_argument("--resolution", choices=RESOLUTIONS, default="coarse", help="default: coarse")
    p_run.add_argument("--seed", type=int, default=0, help="seed of the solver's own randomness (DEM packing)")
    p_run.add_argument("--params", metavar="FILE", help="parameter file (default: the shipped calibrated one)")
    p_run.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p_run.add_argument("--force", action="store_true", help="recompute even if a finished result exists")
    p_run.add_argument("--no-vtk", action="store_true", help="skip the VTK files")
    p_run.add_argument("--quiet", action="store_true", help="no progress bar")
    p_run.add_argument("--json", action="store_true", help="print the result record as JSON")
    if solver_options:
        _add_solver_options("run", p_run)
    p_run.set_defaults(func=cmd_run)

    p_sweep = sub.add_parser("sweep", help="run many cases on dask.distributed (resumable)",
                             description="Run every case of the given series/cases with each solver on "
                                         "dask.distributed. Each result is written atomically to "
                                         "OUT/SOLVER/CASE/result.json; a rerun computes only what is missing.")
    p_sweep.add_argument("cases", nargs="+", metavar="SERIES|CASE|SPEC")
    p_sweep.add_argument("--solver", choices=SOLVERS, action="append", required=True,
                         help="repeat for both: --solver dem --solver fem")
    p_sweep.add_argument("--test", choices=TESTS, default="bend")
    p_sweep.add_argument("--resolution", choices=RESOLUTIONS, default="coarse")
    p_sweep.add_argument("--seed", type=int, action="append", default=None, help="repeatable; default 0")
    p_sweep.add_argument("--out", metavar="DIR", required=True)
    p_sweep.add_argument("--workers", type=_workers, default=None, help="local worker processes (default 1)")
    p_sweep.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler to use instead of a local cluster")
    p_sweep.add_argument("--force", action="store_true")
    p_sweep.add_argument("--quiet", action="store_true")
    p_sweep.add_argument("--json", action="store_true")
    p_sweep.set_defaults(func=cmd_sweep)

    p_cmp = sub.add_parser("compare", help="cross-check DEM and FEM on one case (the main job)",
                           description="Run the DEM and the FEM on a case and on the matrix-only bar, and print "
                                       "TRS, D_TRS and stiffness of both beside the paper's lab and PFC2D numbers, "
                                       "with the distance between their crack paths and the grains both debonded. "
                                       "Writes crosscheck.json, crosscheck.png and every run's result.json/VTK "
                                       "under --out; a rerun reuses finished runs.")
    p_cmp.add_argument("case", nargs="*", metavar="SERIES|CASE|SPEC",
                       help="default: verify-30-40-c50 (the paper's Table 5 segment). A series (concentration, size, "
                            "mix, distribution, rows, random), 'paper' (all six and the Table 5 segment), several "
                            "names, or --layout-seeds run the series compare: every case with both solvers (random "
                            "layouts as an ensemble of layout seeds), agreement.json, report.md, report.html and a "
                            "verdict per claim of the paper under --out; runs in the result store (dtrs store)")
    p_cmp.add_argument("--resolution", choices=RESOLUTIONS, default="coarse")
    p_cmp.add_argument("--solver", choices=SOLVERS, action="append", help="default: both")
    p_cmp.add_argument("--out", metavar="DIR", default="out/compare", help="default: out/compare")
    p_cmp.add_argument("--workers", type=_workers, default=2, help="local worker processes (default 2)")
    p_cmp.add_argument("--layout-seeds", type=int, default=None, metavar="M",
                       help="series: layouts per random case (its own seed and the next M - 1; default 3); the "
                            "random series runs max(6, M)")
    p_cmp.add_argument("--scheduler", metavar="ADDRESS", help="series: the dask scheduler to run on instead of a "
                                                             "local cluster of --workers processes")
    p_cmp.add_argument("--force", action="store_true", help="series: recompute runs the store already holds")
    p_cmp.add_argument("--results-md", metavar="FILE",
                       help="series: also write FILE (docs/results.md) from the report")
    p_cmp.add_argument("--params", action="append", metavar="SOLVER=FILE",
                       help="series: a solver's parameter file instead of its shipped one (repeatable), e.g. "
                            "fem=l0125.json to vary the FEM's nonlocal length; the store keys runs on its content")
    p_cmp.add_argument("--stored-only", action="store_true",
                       help="series: run nothing; report from the runs the store holds and list the rest as not run")
    p_cmp.add_argument("--no-grit", dest="grit", action="store_false",
                       help="skip the single-grit shear check (Table 3, six orientations at H = 230 and 280 um)")
    p_cmp.add_argument("--quiet", action="store_true")
    p_cmp.add_argument("--json", action="store_true")
    if solver_options:
        _add_solver_options("compare", p_cmp)
    p_cmp.set_defaults(func=cmd_compare)

    p_grit = sub.add_parser("grit", help="grit-shear check of both solvers over grain orientation (Table 3)",
                            description="Run the single-grit shear test at H = 230 and 280 um with each solver at "
                                        "six grain orientations over one 60-degree period, and print the critical "
                                        "force per angle, its mean and spread beside the lab's 70.5/67.3 N and the "
                                        "paper's PFC2D. Writes gritcheck.json and gritcheck.png; resumable.")
    p_grit.add_argument("--resolution", choices=RESOLUTIONS, default="coarse")
    p_grit.add_argument("--solver", choices=SOLVERS, action="append", help="default: both")
    p_grit.add_argument("--out", metavar="DIR", default="out/grit", help="default: out/grit")
    p_grit.add_argument("--workers", type=_workers, default=2, help="local worker processes (default 2)")
    p_grit.add_argument("--quiet", action="store_true")
    p_grit.add_argument("--json", action="store_true")
    p_grit.set_defaults(func=cmd_grit)

    p_store = sub.add_parser("store", help="the result store: list or clean up finished runs",
                             description="The one result store of both solvers (compare/store.py): $DTRS_STORE when "
                                         "set, else OUT/store under --out. 'ls' lists its runs (stale: made by other "
                                         "code than the current), 'gc' deletes the stale ones (and with "
                                         "--unfinished, folders of runs that never finished).")
    store_sub = p_store.add_subparsers(dest="store_command", metavar="ls|gc", required=True)
    for nm, hp in (("ls", "list the stored runs"), ("gc", "delete stale runs")):
        ps = store_sub.add_parser(nm, help=hp)
        ps.add_argument("--out", metavar="DIR", default="out/compare",
                        help="the output tree whose store to use (default out/compare); ignored when DTRS_STORE is set")
        ps.add_argument("--json", action="store_true")
        if nm == "gc":
            ps.add_argument("--dry-run", action="store_true", help="list what would be deleted")
            ps.add_argument("--unfinished", action="store_true",
                            help="also delete folders without a finished record (a killed run's checkpoint, or a "
                                 "run in progress)")
        ps.set_defaults(func=cmd_store)

    p_cal = sub.add_parser("calibrate", help="run a solver's calibration and write its parameter file",
                           description="Calibrate a solver against the paper's lab data (Tables 1-3) and write "
                                       "the parameter file every other command uses by default.")
    p_cal.add_argument("solver", choices=SOLVERS)
    p_cal.add_argument("--out", metavar="FILE", required=True, help="parameter file to write")
    p_cal.add_argument("--resolution", choices=RESOLUTIONS, action="append", default=None,
                       help="levels to calibrate (repeatable; default coarse); a DEM file's other levels are kept")
    p_cal.add_argument("--quiet", action="store_true")
    p_cal.add_argument("--json", action="store_true")
    if solver_options:
        _add_solver_options("calibrate", p_cal)
    p_cal.set_defaults(func=cmd_calibrate)

    from compare.diagnose.command import add_parser as add_diagnose_parser

    add_diagnose_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(solver_options=False) if argv and argv[0] in SOLVERLESS_COMMANDS else build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "seed", None) is None and args.command == "sweep":
        args.seed = [0]
    if getattr(args, "resolution", None) is None and args.command == "calibrate":
        args.resolution = ["coarse"]
    try:
        code = args.func(args)
        sys.stdout.flush()              # a closed pipe shows here, inside the handlers below
        return code
    except (CasesError, ValueError) as exc:  # bad input, caught before expensive work
        if os.environ.get("DTRS_DEBUG"):
            raise
        print(f"dtrs: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # a run that failed (instability, no convergence): never a silent number
        if os.environ.get("DTRS_DEBUG"):
            raise
        print(f"dtrs: run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if os.environ.get("DTRS_DEBUG"):
            raise
        print(_interrupt_message(args), file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (``dtrs cases show ... | head``): no traceback, and none at exit either
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141                      # 128 + SIGPIPE, what a shell reports for a writer killed by it


def _interrupt_message(args) -> str:
    """What an interrupt leaves, for the command that was running: only a DEM run keeps a checkpoint."""
    solvers = getattr(args, "solver", None)
    solvers = [solvers] if isinstance(solvers, str) else list(solvers or ())
    if args.command in ("compare", "grit") and not solvers:
        solvers = ["dem", "fem"]
    if args.command == "calibrate":
        solvers = [args.solver]
    text = "dtrs: interrupted. Finished results are kept (each run's folder holds its complete old or new set); "
    if "dem" in solvers:
        text += ("a DEM run in progress saved a checkpoint at most 5 minutes old (DTRS_CHECKPOINT_S)"
                 + ("; an FEM run in progress is lost (the FEM keeps no checkpoint)" if "fem" in solvers else "")
                 + ": rerun the same command to go on from there.")
    elif "fem" in solvers:
        text += "an FEM run in progress is lost (the FEM keeps no checkpoint): rerun the same command to compute it."
    else:
        text += "rerun the same command to go on."
    return text


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
