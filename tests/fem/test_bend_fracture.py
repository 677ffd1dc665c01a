"""Bend test with matrix fracture: mesh objectivity of the peak, the record, clear failures.

Mesh objectivity (issue 4): the matrix-only bar meshed with h = 0.12 and
0.06 mm in the band between the pins (one halving); the peak line force must agree within
2 % (measured: 1263.1 and 1262.4 N/mm at h = 0.12 and 0.06 with the trial
parameters, 0.06 %). The local crack band failed this test (peak +5 % per
halving of h), which is why the matrix damage is nonlocal (docs/model-fem.md).
"""

import numpy as np
import pytest

from cases import get_layout
from fem import api
from fem.bend import run_bend
from fem.errors import FEMConvergenceError


def band(h):
    return dict(h_far=0.6, h_band=h, h_grain=h, h_contact=0.1, band_half_mm=1.5, grain_edge_segments=3)


@pytest.mark.slow
def test_matrix_peak_is_mesh_objective(trial_params):
    peaks = [run_bend(get_layout("matrix"), trial_params, band(h)).peak_line_force for h in (0.12, 0.06)]
    spread = (max(peaks) - min(peaks)) / np.mean(peaks)
    assert spread < 0.02, f"peaks {peaks}"


@pytest.mark.slow
def test_matrix_bend_record(tmp_path, trial_params):
    rec = api.run("matrix", params=trial_params, out_dir=tmp_path, progress=False)
    assert rec.test == "bend" and rec.stiffness_definition == "load_pin_travel"
    # a brittle bar: the TRS read by the beam formula lies above the tensile strength (modulus of rupture)
    # but well within twice it
    assert 1.0 < rec.trs_mpa / trial_params["matrix"]["ft_mpa"] < 2.0
    assert rec.peak_force_n == pytest.approx(max(rec.force_n))
    assert rec.extra["termination"] in ("force_drop", "broken_after_peak")
    # the crack runs up from the tensile face near midspan
    path = np.array(rec.crack_path_mm)
    assert path.shape[0] >= 5
    assert np.all(np.abs(path[:, 0] - 15.0) < 1.5)
    assert path[:, 1].min() < 0.2
    # pin-travel stiffness below the gauge one (contact indentation); the gauge one within 15 % above
    # Timoshenko (646.8 N/mm per mm): the 10-40 % secant reaches ~0.8 mm travel, where the rolling
    # supports add more than at 0.3 mm (measured 733 N/mm)
    kg = rec.extra["stiffness_midspan_gauge_n_per_mm"] / rec.thickness_mm
    kp = rec.stiffness_n_per_mm / rec.thickness_mm
    assert 500 < kp < kg < 1.15 * 646.8
    assert (tmp_path / "result.json").is_file() and (tmp_path / "fem.pvd").is_file()


def test_non_converging_step_raises_a_clear_error(trial_params, monkeypatch):
    """Before the peak, a step that fails at the smallest step size stops the run with an error
    that names the pin travel; it never returns a silent result."""
    from fem import solve

    real = solve.Model.solve_step

    def failing(self, control, max_iter=None, u0=None):
        ok, u, info, st = real(self, control, max_iter, u0)
        return (ok and control["load"] < 0.5), u, info, st

    monkeypatch.setattr(solve.Model, "solve_step", failing)
    coarse = band(0.3) | {"h_contact": 0.3}
    with pytest.raises(FEMConvergenceError, match=r"pin travel 0\.[45]\d* mm did not converge at the smallest step"):
        run_bend(get_layout("matrix"), trial_params, coarse)


@pytest.mark.slow
def test_fine_level_averages_on_the_background_grid(trial_params):
    """At the fine level the explicit nonlocal matrix would hold ~4e8 pairs (tens of GB); the model
    then averages on the background grid (fem.models.GridAveraging), whose average differs from the
    explicit one by < 0.5 % on a bending field (measured 0.26 % at coarse; test_linsolve.py)."""
    from fem.bend import build_bend_model
    from fem.models import GridAveraging

    model, _ = build_bend_model(get_layout("matrix"), trial_params, "fine")
    assert isinstance(model.averaging, GridAveraging)
    with pytest.raises(ValueError, match="too fine for the explicit averaging matrix"):
        from fem.models import nonlocal_averaging

        cen = model.bulk.mesh.p[:, model.bulk.mesh.t].mean(axis=1).T
        nonlocal_averaging(cen, model.bulk.area, model.crack_mask, 0.25, method="explicit")
