"""The planted-effect check of test_diagnose_planted.py on other case sets of fem_runs.json (prints one line per
mechanism: its effect per case, the verdict, the held-out RMSE baseline -> extended and in how many folds it was
named), for docs/diagnosis.md's case-set experiment. The same data, noise seeds and settings as the tests.

    PYTHONPATH=$PWD python tests/diagnose/data/case_sets.py [four|six|four+800|four+700 ...]
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parents[2]))

import test_diagnose_planted as T  # noqa: E402
from conftest import DATA, PLANTED_CASES, Stored  # noqa: E402

FOUR = list(PLANTED_CASES)
SETS = {"four": FOUR, "six": FOUR + ["r60-800", "r35-700"], "four+800": FOUR + ["r60-800"],
        "four+700": FOUR + ["r35-700"]}


def main(argv=None):
    names = (argv if argv is not None else sys.argv[1:]) or list(SETS)
    full = Stored(json.loads(DATA.read_text()))
    for name in names:
        st = full.subset(SETS[name])
        print(f"== {name}: {st.cases}")
        for mech in T.MECHANISMS:
            truth = st.hidden(mech)
            y, sigma, rng = T._data(st, truth, T.SEED + 10 * sorted(st.data["hidden"]).index(mech))
            r = T._diagnose(st, y, sigma, rng)
            sel, (rb, re_, folds, _) = r["sel"], r["gain"]
            named = sum(1 for f in folds if f.get("cause") == mech)
            eff = ", ".join(f"{100 * (t / b - 1):+.1f}" for t, b in zip(truth, st.b))
            print(f"{mech}: [{eff}] %; {sel.kind}, cause {sel.cause}, ambiguous with {sel.ambiguous_with}; "
                  f"held-out RMSE {rb:.1f} -> {re_:.1f} MPa (halved: {re_ <= 0.5 * rb}); named in {named} of "
                  f"{len(folds)} folds")
        for what, truth, k in (("noise only", st.b, 1), ("outside (matrix ft x 0.9)", st.outside(), 2)):
            y, sigma, rng = T._data(st, truth, T.SEED + k)
            print(f"{what}: {T._diagnose(st, y, sigma, rng, gain=False)['sel'].kind}")


if __name__ == "__main__":
    main()
