"""The ``dtrs`` command line: a thin shell over library functions.

    dtrs cases                      the catalogue: count, concentration, L_total per case
    dtrs cases show CASE|SPEC       derived numbers of one layout; --plot draws it
    dtrs measured [FILE]            validate and print a measured-data CSV

Every subcommand takes --help; --json prints machine-readable output.
A bad case name, spec or file exits with status 2 and a message that names
what is wrong and what is allowed.
"""

from __future__ import annotations

import argparse
import json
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
    rows = load_measured(args.file) if args.file else paper_lab()
    if args.json:
        print(json.dumps([dict(case=r.case, quantity=r.quantity, value=r.value, std=r.std, n=r.n, note=r.note)
                          for r in rows], indent=1))
        return 0
    print(f"{'case':28s} {'quantity':22s} {'value':>9s} {'std':>7s} {'n':>4s}  note")
    for r in rows:
        print(f"{r.case:28s} {r.quantity:22s} {r.value:9.4g} {_fmt(r.std, '.3g'):>7s} {_fmt(r.n, 'd'):>4s}  {r.note}")
    print(f"\n{len(rows)} rows, all valid ({args.file or 'the paper lab data shipped with dtrs'})")
    return 0


# ------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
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
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CasesError as exc:
        print(f"dtrs: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
