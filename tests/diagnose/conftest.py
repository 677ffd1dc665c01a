"""Stored FEM runs (tests/diagnose/data/fem_runs.json, made by make_fem_runs.py beside it) as the
diagnosis's inputs: baselines, surrogates from the screening-grid runs, the hidden and outside runs."""

import json
from pathlib import Path

import numpy as np
import pytest

from cases import Layout
from cases.mechanisms import MECHANISMS
from compare.diagnose.pipeline import layout_features
from compare.diagnose.screen import SCREEN_GRID, Surrogate

DATA = Path(__file__).parent / "data" / "fem_runs.json"


class Stored:
    def __init__(self, data, cases=None):
        self.data = data
        self.cases = list(data["cases"]) if cases is None else list(cases)
        self.layouts = {k: Layout.from_dict(v) for k, v in data["cases"].items()}
        runs = [r for r in data["runs"] if "error" not in r]
        self.errors = [r for r in data["runs"] if "error" in r]
        base = {r["case"]: r["trs_mpa"] for r in runs if r["role"] == "baseline"}
        self.b = np.array([base[c] for c in self.cases])
        self.features = np.array([layout_features(self.layouts[c]) for c in self.cases])
        self._runs = runs

    def subset(self, cases) -> "Stored":
        """The same runs on some of the cases only."""
        return Stored(self.data, cases)

    def value(self, case, mech, theta, role):
        for r in self._runs:
            if r["case"] == case and r["mechanism"] == mech and r["role"] == role and (
                    theta is None or abs(r["theta"] - theta) < 1e-12):
                return self.b[self.cases.index(case)] if r.get("same_as_baseline") else r["trs_mpa"]
        return None

    def vector(self, mech, theta, role):
        v = [self.value(c, mech, theta, role) for c in self.cases]
        return None if any(x is None for x in v) else np.array(v)

    def hidden(self, mech):
        return self.vector(mech, self.data["hidden"][mech], "hidden")

    def jitter_rel(self):
        """RMS relative TRS change of a physically negligible perturbation (the runs' numerical noise)."""
        v = self.vector("thermal_residual", self.data.get("jitter_misfit", 1e-5), "jitter")
        return None if v is None else float(np.sqrt(np.mean((v / self.b - 1.0) ** 2)))

    def outside(self):
        return self.vector(None, None, "outside")

    def surrogates(self, mechanisms=None):
        """One surrogate per mechanism from the stored grid runs (nodes without runs are left out)."""
        out = {}
        for m in mechanisms or SCREEN_GRID:
            null = MECHANISMS[m].fitted.null
            nodes, rel = [null], [np.zeros(len(self.cases))]
            for v in SCREEN_GRID[m]:
                vec = self.vector(m, float(v), "grid")
                if vec is not None:
                    nodes.append(float(v))
                    rel.append(vec / self.b - 1.0)
            if len(nodes) < 2:
                continue
            order = np.argsort(nodes)
            out[m] = Surrogate(m, np.array(nodes)[order], np.array(rel)[order])
        return out


#: the planted tests' cases; the JSON's further cases (r60-800, r35-700: grains above the size law's 550 um
#: reference) are the case-set experiment of docs/diagnosis.md ("What the cases can tell apart"), fixture stored_all
PLANTED_CASES = ("r25-550", "r50-550", "mix-550-270", "row-face")


def _load():
    if not DATA.is_file():
        pytest.fail(f"{DATA} missing: run tests/diagnose/data/make_fem_runs.py")
    return Stored(json.loads(DATA.read_text()))


@pytest.fixture(scope="session")
def stored_all():
    return _load()


@pytest.fixture(scope="session")
def stored(stored_all):
    return stored_all.subset(PLANTED_CASES)
