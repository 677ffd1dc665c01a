"""The grit cross-check over orientation: per-angle forces, their mean against the lab."""

import json

import numpy as np
import pytest

from cases import ResultRecord, get_layout
from compare.grit import default_seeds, format_grit, grit_check, summarise


def fake_grit(case, solver, test, resolution, seed, params, out_dir, force, progress):
    """A pretend solver whose critical force is 60 + 10 cos(6 angle) N, + 5 N for the fem, + 3 (seed - 1) N."""
    assert test == "grit_shear"
    layout = get_layout(case)
    a = np.deg2rad(layout.grains[0].angle_deg)
    f = 60.0 + 10.0 * np.cos(6 * a) + (5.0 if solver == "fem" else 0.0) + 3.0 * (seed - 1)
    if solver == "fem" and layout.grains[0].angle_deg == 30.0:
        raise RuntimeError("no drop found")
    rec = ResultRecord(test=test, solver=solver, case=layout.label, resolution=resolution,
                       layout_hash=layout.content_hash(), thickness_mm=0.55, critical_force_n=float(f), seed=seed)
    rec.save(out_dir / "result.json")
    return rec, False


def test_grit_check_means_over_orientation(tmp_path):
    c = grit_check(out_root=tmp_path, workers=2, processes=False, run=fake_grit, progress=False,
                   seeds={"dem": (0, 1, 2), "fem": (1,)})
    dem = c.cases["grit-h230"].solvers["dem"]
    # the DEM runs three packings (seeds 0, 1, 2: -3, 0, +3 N), averaged per angle
    assert dem.seeds == [0, 1, 2] and dem.per_seed_n[0][0] == pytest.approx(67.0)
    # the cos(6a) term averages out exactly over six angles evenly spread over 60 deg
    assert dem.mean_n == pytest.approx(60.0)
    assert dem.critical_force_n[0] == pytest.approx(70.0) and dem.min_n == pytest.approx(47.0)  # seed 0 at 30 deg
    assert c.cases["grit-h230"].lab_n == 70.5 and c.cases["grit-h280"].pfc2d_n == 68.0  # Table 3
    assert dem.error_pct == pytest.approx(100 * (60.0 - 70.5) / 70.5)
    assert dem.std_n == pytest.approx(np.std([60 + 10 * np.cos(np.deg2rad(6 * a)) + 3 * (k - 1)
                                              for k in range(3) for a in range(0, 60, 10)], ddof=1))
    # packing means 57 / 60 / 63 N (the cos term averages out): standard error 3 / sqrt(3) over packings
    assert dem.se_n == pytest.approx(3.0 / np.sqrt(3.0))
    fem = c.cases["grit-h280"].solvers["fem"]
    assert fem.se_n is None                  # one seed
    assert fem.critical_force_n[3] is None  # the failed 30-deg run is kept as a gap, not a number
    assert fem.mean_n == pytest.approx(np.mean([65 + 10 * np.cos(np.deg2rad(6 * a)) for a in (0, 10, 20, 40, 50)]))
    assert any("no drop found" in v for v in c.failures.values())
    saved = json.loads((tmp_path / "gritcheck.json").read_text())
    assert saved["cases"]["grit-h280"]["solvers"]["dem"]["mean_n"] == pytest.approx(60.0)
    assert (tmp_path / "gritcheck.png").stat().st_size > 5_000
    text = format_grit(c)
    assert "grit-h230" in text and "70.5" in text and "FAILED" in text


def test_summarise_without_forces():
    assert summarise([None, None], 70.5) == {}
    s = summarise([70.5], 70.5)
    assert s["std_n"] == 0.0 and s["error_pct"] == 0.0


def test_the_dem_grit_check_runs_the_packings_its_calibration_used():
    from dem.calibrate import GRIT_PACKINGS
    assert default_seeds("coarse") == {"dem": tuple(range(GRIT_PACKINGS["coarse"])), "fem": (0,)}
    assert len(default_seeds("coarse")["dem"]) == 12 and len(default_seeds("default")["dem"]) == 12
    assert default_seeds("fine")["dem"] == (0, 1, 2)
