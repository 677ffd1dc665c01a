"""The packing generators (dem.packing.METHODS): the stratified one's voids, its determinism, the choice's keys."""

import numpy as np
import pytest

from dem import params as P
from dem.packing import METHODS, SOLID_FRACTION, pack_box, pack_box_cached

MM = 1e-3
# the coarse matrix bar's packing box (30 x 6 mm, dem.model.build_model) and its pins (cases: span 25 mm)
BAR_MM, SPAN_MM = (30.0, 6.0), 25.0


def loosest_tension_window(p, side_mm=1.0, min_stress=0.5) -> float:
    """Porosity of the loosest ``side_mm`` window (centres on a 0.5 mm grid, the disc area of the centres
    inside over the window) where the bar's nominal bending stress is at least ``min_stress`` of its peak:
    bench/dem_first_breaks.py's loosest_window, the measure the bar's TRS follows (docs/validation-dem.md)."""
    x, r = p.x / MM, p.r / MM
    (w, h), mid = BAR_MM, 0.5 * BAR_MM[0]
    worst = 0.0
    for cx in np.arange(side_mm / 2, w - side_mm / 2 + 1e-9, 0.5):
        for cy in np.arange(side_mm / 2, h / 2 + 1e-9, 0.5):
            if max(0.0, 1.0 - abs(cx - mid) / (0.5 * SPAN_MM)) * (1.0 - 2.0 * cy / h) < min_stress:
                continue
            s = (np.abs(x[:, 0] - cx) < side_mm / 2) & (np.abs(x[:, 1] - cy) < side_mm / 2)
            worst = max(worst, 1.0 - float(np.sum(np.pi * r[s] ** 2)) / side_mm**2)
    return worst


def test_stratified_bar_has_no_void_on_the_tension_side_and_exact_porosity():
    """Seed 7 of the coarse bar: the Poisson generator leaves a 1 mm window of porosity 0.489 on the tension
    side (0.24-0.49 over seeds 0-7; bench/dem_packing_voids.json, method ``shipped``); the stratified one reads
    0.24-0.30 over the same seeds (method ``library``), so 0.32 is the bound. Its porosity is 1 - 0.82 exactly
    (the radii are scaled to the box's solid area; a Poisson draw reads 0.177-0.186 over seeds 0-7)."""
    p = pack_box(BAR_MM[0] * MM, BAR_MM[1] * MM, 0.1 * MM, 1.66, seed=7, max_iter=40000, method="stratified")
    assert loosest_tension_window(p) <= 0.32
    porosity = 1.0 - float(np.sum(np.pi * p.r**2)) / (p.width * p.height)
    assert porosity == pytest.approx(1.0 - SOLID_FRACTION, abs=1e-9)
    assert p.max_overlap < 1e-2 * p.r.min()
    tol = 1e-2 * p.r.min()
    assert np.all(p.x - p.r[:, None] > -tol) and np.all(p.x + p.r[:, None] < np.array([p.width, p.height]) + tol)


def test_stratified_reproducible_by_seed_and_seed_matters():
    a = pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=4, method="stratified")
    b = pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=4, method="stratified")
    c = pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=5, method="stratified")
    d = pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=4)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.r, b.r)
    assert not np.array_equal(a.x, c.x)
    assert not np.array_equal(a.x, d.x)


def test_bad_packing_name_names_field_value_and_allowed():
    with pytest.raises(ValueError, match=r"packing = 'hex': allowed \['poisson', 'stratified'\]"):
        pack_box(3e-3, 2e-3, 1e-4, 1.66, seed=0, method="hex")
    from dem.model import build_model
    with pytest.raises(ValueError, match=r"packing = 'hex'"):
        build_model(None, "coarse", seed=0, box_mm=(2.0, 1.0), packing="hex")
    doc, _ = P.load(None)
    doc["levels"]["coarse"]["packing"] = "hex"
    with pytest.raises(ValueError,
                       match=r"params\.levels\.coarse\.packing = 'hex': allowed \['poisson', 'stratified'\]"):
        P.validate(doc)


def test_packing_choice_keys_the_params_hash_and_the_packing_cache(tmp_path, monkeypatch):
    """The default generator leaves a level's params_hash as it was (the goldens' runs keep their keys); the
    stratified one changes it, and the packing cache files the two apart."""
    doc, _ = P.load(None)
    plain = P.params_hash(doc["levels"]["coarse"])
    for method in METHODS:
        d, _ = P.load(None)
        d["levels"]["coarse"]["packing"] = method
        lv = P.validate(d)["levels"]["coarse"]
        assert P.packing_method(lv) == method
        assert (P.params_hash(lv) == plain) == (method == "poisson")
    monkeypatch.setenv("DTRS_CACHE", str(tmp_path))
    a = pack_box_cached(2e-3, 1e-3, 1e-4, 1.66, 3)
    b = pack_box_cached(2e-3, 1e-3, 1e-4, 1.66, 3, method="stratified")
    files = sorted(f.name for f in (tmp_path / "dem_packings").iterdir())
    assert len(files) == 2 and sum("_mstratified" in f for f in files) == 1
    assert not np.array_equal(a.x, b.x)
    again = pack_box_cached(2e-3, 1e-3, 1e-4, 1.66, 3, method="stratified")
    assert np.array_equal(again.x, b.x)
