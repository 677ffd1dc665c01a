"""The planted-effect check of test_diagnose_planted.py on case sets and row sets of fem_runs.json (prints one line
per mechanism: its effect per row, the verdict, the held-out RMSE baseline -> extended and in how many folds it
was named), for docs/diagnosis.md's tables. The same data, noise seeds and settings as the tests.

    PYTHONPATH=$PWD python tests/diagnose/data/case_sets.py [--quantities trs|trs+stiffness] [--cases A,B,...]
"""

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parents[2]))

import numpy as np  # noqa: E402
import test_diagnose_planted as T  # noqa: E402
from compare.diagnose import stats  # noqa: E402
from conftest import DATA, STIFFNESS, TRS, Stored  # noqa: E402

QUANTITIES = {"trs": (TRS,), "trs+stiffness": (TRS, STIFFNESS)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quantities", choices=list(QUANTITIES), default="trs")
    ap.add_argument("--cases", help="comma-separated case names (default: every row case of the JSON)")
    args = ap.parse_args(argv)
    full = Stored(json.loads(DATA.read_text()))
    st = full.subset(args.cases.split(",") if args.cases else None, QUANTITIES[args.quantities])
    print(f"== {st.cases} x {st.quantities}")
    for mech in T.MECHANISMS:
        truth = st.hidden(mech)
        if truth is None:
            print(f"{mech}: runs missing")
            continue
        y, sigma, rng = T._data(st, truth, T.SEED + 10 * sorted(st.data["hidden"]).index(mech))
        r = T._diagnose(st, y, sigma, rng)
        sel, (rb, re_, folds, _) = r["sel"], r["gain"]
        named = sum(1 for f in folds if f.get("cause") == mech)
        eff = ", ".join(f"{100 * (t / b - 1):+.1f}" for t, b in zip(truth, st.b))
        print(f"{mech}: [{eff}] %; {sel.kind}, cause {sel.cause}, ambiguous with {sel.ambiguous_with}; "
              f"held-out RMSE {rb:.4g} -> {re_:.4g} (halved: {re_ <= 0.5 * rb}); named in {named} of "
              f"{len(folds)} folds; scores " + ", ".join(f"{c.name[:8]} {c.score:.2f}/{c.p_value:.3f}"
                                                         for c in sel.candidates[:3])
              + f"; catch-all {sel.catch_all.score:.2f}")
    sigma = T.REL_NOISE * st.b if st.jitter_rel() is None else np.sqrt((T.REL_NOISE * st.b) ** 2 +
                                                                       (st.jitter_rel() * st.b) ** 2)
    truths = {m: st.hidden(m) for m in T.MECHANISMS if st.hidden(m) is not None}
    sep = stats.separability(truths, st.b, sigma, st.surrogates())
    print("separability (noise-free, at the tests' sigma): detect; mimics within 2; nearest other")
    for a in truths:
        others = {m: v for m, v in sep["mimic"][a].items() if m != a}
        near = min(others, key=others.get) if others else None
        print(f"  {a}: detect {sep['detect'][a]:.1f}; own {sep['mimic'][a].get(a, float('nan')):.1f}; within 2: "
              f"{[f'{m} {v:.1f}' for m, v in others.items() if v < stats.AMBIGUOUS_DCHI2]}; nearest "
              f"{near} {others.get(near, float('nan')):.1f}")
    for what, truth, k in (("noise only", st.b, 1), ("outside (matrix ft x 0.9)", st.outside(), 2)):
        if truth is None:
            print(f"{what}: runs missing")
            continue
        y, sigma, rng = T._data(st, truth, T.SEED + k)
        print(f"{what}: {T._diagnose(st, y, sigma, rng, gain=False)['sel'].verdict}")


if __name__ == "__main__":
    main()
