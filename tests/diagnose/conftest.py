"""Stored FEM runs (tests/diagnose/data/fem_runs.json, made by make_fem_runs.py beside it) as the
diagnosis's inputs: baselines, surrogates from the screening-grid runs, the hidden and outside runs.

A row is a (case, quantity) pair, as in `dtrs diagnose`: the bend TRS, optionally the bend stiffness too.
stiff_matrix's stiffness rows carry its fixture compliance (the lever c_f = factor / k_m, k_m the stiffness
of the matrix bar of the same specimen, the stored case "matrix"), as compare.diagnose.pipeline applies it."""

import json
from pathlib import Path

import numpy as np
import pytest

from cases import Layout
from cases.mechanisms import MECHANISMS, extend
from compare.diagnose.pipeline import layout_features
from compare.diagnose.screen import SCREEN_GRID, Surrogate

DATA = Path(__file__).parent / "data" / "fem_runs.json"
TRS, STIFFNESS = "trs_mpa", "stiffness_n_per_mm"


def _base_constants():
    from compare.diagnose.runs import base_constants, solver_params

    return base_constants("fem", solver_params("fem"))


class Stored:
    def __init__(self, data, cases=None, quantities=(TRS,)):
        self.data = data
        self.cases = [c for c in data["cases"] if c != "matrix"] if cases is None else list(cases)
        self.quantities = tuple(quantities)
        self.rows = [(c, q) for q in self.quantities for c in self.cases]
        self.layouts = {k: Layout.from_dict(v) for k, v in data["cases"].items()}
        runs = [r for r in data["runs"] if "error" not in r]
        self.errors = [r for r in data["runs"] if "error" in r]
        self._base = {(r["case"], q): r.get(q) for r in runs if r["role"] == "baseline" for q in (TRS, STIFFNESS)}
        self.b = np.array([self._base[row] for row in self.rows])
        feats = []
        for c, q in self.rows:   # the pipeline's features: the layout's, and an indicator per further quantity
            feats.append(layout_features(self.layouts[c]) + [float(q == p) for p in self.quantities[1:]])
        self.features = np.array(feats)
        self._runs = runs

    def subset(self, cases=None, quantities=None) -> "Stored":
        """The same runs on some of the cases (and quantities) only."""
        return Stored(self.data, self.cases if cases is None else cases,
                      self.quantities if quantities is None else quantities)

    def value(self, case, quantity, mech, theta, role):
        for r in self._runs:
            if r["case"] == case and r["mechanism"] == mech and r["role"] == role and (
                    theta is None or abs(r["theta"] - theta) < 1e-12):
                v = self._base[(case, quantity)] if r.get("same_as_baseline") else r[quantity]
                if quantity == STIFFNESS and mech == "stiff_matrix":
                    comp = extend(self.layouts[case], mech, theta, _base_constants()).levers.fixture_compliance_factor
                    v = 1.0 / (1.0 / v + comp / self._base[("matrix", STIFFNESS)])
                return v
        return None

    def vector(self, mech, theta, role):
        v = [self.value(c, q, mech, theta, role) for c, q in self.rows]
        return None if any(x is None for x in v) else np.array(v)

    def hidden(self, mech):
        return self.vector(mech, self.data["hidden"][mech], "hidden")

    def jitter_rel(self):
        """Per row: the RMS relative change of its quantity under a physically negligible perturbation, over the
        cases (the runs' numerical noise)."""
        v = self.vector("thermal_residual", self.data.get("jitter_misfit", 1e-5), "jitter")
        if v is None:
            return None
        rel = v / self.b - 1.0
        out = np.zeros(len(self.rows))
        for q in self.quantities:
            k = np.array([row[1] == q for row in self.rows])
            out[k] = np.sqrt(np.mean(rel[k] ** 2))
        return out

    def outside(self):
        return self.vector(None, None, "outside")

    def surrogates(self, mechanisms=None):
        """One surrogate per mechanism from the stored grid runs (nodes without runs are left out)."""
        out = {}
        for m in mechanisms or SCREEN_GRID:
            null = MECHANISMS[m].fitted.null
            nodes, rel = [null], [np.zeros(len(self.rows))]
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


def _load():
    if not DATA.is_file():
        pytest.fail(f"{DATA} missing: run tests/diagnose/data/make_fem_runs.py")
    return Stored(json.loads(DATA.read_text()))


@pytest.fixture(scope="session")
def stored_all():
    return _load()


@pytest.fixture(scope="session")
def stored(stored_all):
    return stored_all
