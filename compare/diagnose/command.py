"""The ``dtrs diagnose`` subcommand (registered by compare.cli)."""

from __future__ import annotations

import json
from pathlib import Path

HELP = "what the simulation gets wrong in measured data, its cause from the catalogue, and the gain"
DESCRIPTION = (
    "Run the calibrated model on every measured case (stored runs are reused), test for a discrepancy beyond the "
    "measurement, numerical and layout scatter, score every mechanism of the catalogue out of sample against the "
    "null and a generic catch-all (family-wise false-positive rate controlled by a bootstrap of the whole selection "
    "under the null), name a cause or say why not, and give the held-out RMSE of the baseline and the extended "
    "model. Writes diagnosis.json, diagnosis.md and diagnosis.html in --out. See docs/diagnosis.md.")


def add_parser(sub) -> None:
    from cases.mechanisms import MECHANISMS
    from cases.result import RESOLUTIONS

    p = sub.add_parser("diagnose", help=HELP, description=DESCRIPTION)
    p.add_argument("file", metavar="MEASURED.csv", help="measured data (the format `dtrs measured` validates)")
    p.add_argument("--solver", choices=("dem", "fem"), default="fem")
    p.add_argument("--resolution", choices=list(RESOLUTIONS), default="coarse")
    p.add_argument("--out", required=True, metavar="DIR", help="where the diagnosis files go")
    p.add_argument("--store", metavar="DIR",
                   help="the result store (compare/store.py, shared with `dtrs compare`; default: $DTRS_STORE, "
                        "else DIR/store); runs found there are reused")
    p.add_argument("--mechanisms", metavar="NAME,...",
                   help=f"a subset of the catalogue (default all: {','.join(MECHANISMS)}); 'none': only the "
                        "discrepancy test")
    p.add_argument("--layout-seeds", type=int, default=2, metavar="K",
                   help="layouts per random/mix recipe for the layout spread (default 2)")
    p.add_argument("--no-grit-orientations", action="store_true",
                   help="a grit case as its one layout (default: the mean over its six orientations)")
    p.add_argument("--refine-cases", type=int, default=1, metavar="K",
                   help="cases rerun one resolution finer for the numerical uncertainty (default 1; 0: none)")
    p.add_argument("--numerical-rel", type=float, metavar="X",
                   help="relative numerical uncertainty measured elsewhere (replaces --refine-cases)")
    p.add_argument("--assumed-cv", type=float, metavar="CV",
                   help="specimen coefficient of variation for rows that report no std (sem = CV value / sqrt n)")
    p.add_argument("--screen", choices=("all", "far", "adaptive"), default="adaptive",
                   help="screening runs per mechanism and case: every grid value, the far end only, or "
                        "the far end first and the rest of the grid for the leading candidates only (default)")
    p.add_argument("--bootstrap", type=int, default=400, metavar="B", help="null replicates (default 400)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    p.add_argument("--workers", type=int, metavar="N", help="local dask workers for the model runs (default: none, "
                                                             "one run at a time in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the model runs on the dask cluster at ADDRESS")
    p.add_argument("--json", action="store_true", help="print diagnosis.json")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_diagnose)


def cmd_diagnose(args) -> int:
    from cases.measured import load_measured

    from .pipeline import DiagnoseError, diagnose
    from .report import write

    rows = load_measured(args.file)
    mechs = None
    if args.mechanisms == "none":
        mechs = []  # the discrepancy test alone
    elif args.mechanisms:
        mechs = [m.strip() for m in args.mechanisms.split(",") if m.strip()]
    if args.bootstrap < 19:
        raise DiagnoseError(f"--bootstrap = {args.bootstrap}: allowed >= 19 (a p-value below 0.05 needs 19 replicates)")
    if args.workers is not None and args.workers < 1:
        raise DiagnoseError(f"--workers = {args.workers}: allowed an integer >= 1")
    out = Path(args.out)
    from compare.store import store_root

    store = Path(args.store) if args.store else store_root(out)
    d = diagnose(rows, solver=args.solver, resolution=args.resolution, store=store, mechanisms=mechs,
                 layout_seeds=args.layout_seeds, refine_cases=args.refine_cases, assumed_cv=args.assumed_cv,
                 scheduler=args.scheduler, workers=args.workers, bootstrap=args.bootstrap, seed=args.seed,
                 screen=args.screen, numerical_rel=args.numerical_rel,
                 grit_orientations=not args.no_grit_orientations, scratch_root=out,
                 progress=not args.quiet)
    j = write(d, out)
    if args.json:
        print(json.dumps(j, indent=1))
    elif not args.quiet:
        print(f"verdict: {j['verdict']}")
        print(f"held-out RMSE: baseline {j['rmse_baseline']:.4g}, extended {j['rmse_extended']:.4g}")
        print(f"wrote {out / 'diagnosis.json'}, diagnosis.md, diagnosis.html")
    return 0
