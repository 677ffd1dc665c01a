"""The DEM's golden regression records at coarse (tests/dem/goldens_coarse.json, written by
bench/dem_goldens.py, which records the commit, command, date and tolerances): a change that moves the
matrix bar's or the Table 5 segment's bend, or the matrix UCS, past its tolerance fails here.

Regenerating the goldens is a deliberate commit (``PYTHONPATH=. python bench/dem_goldens.py``), and so is a
new shipped parameter file: the goldens name the parameter hash they were made with."""

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
GOLDENS = json.loads((ROOT / "tests" / "dem" / "goldens_coarse.json").read_text())


def _check(script, name, rec=None):
    g = GOLDENS["runs"][name]
    got = script.measure(name) if rec is None else script.quantities(name, rec)
    assert got["params_hash"] == g["params_hash"], (
        f"the shipped coarse parameters are not those golden {name!r} was made with (commit {g['commit']}): "
        f"regenerate the goldens with bench/dem_goldens.py in the commit that ships them")
    bad = script.compare(name, got, g)
    assert not bad, "; ".join(bad) + f" (golden from commit {g['commit']}, {g['date_utc']}: {g['command']})"


def test_golden_tolerances_are_the_scripts(goldens_script):
    """The file's tolerances are the script's (a hand edit of the file would show here)."""
    script = goldens_script
    for name, g in GOLDENS["runs"].items():
        assert {q: list(t) for q, t in script.TOLERANCES[name].items()} == g["tolerances"], name
        assert g["commit"] and g["command"] and g["date_utc"]


def test_matrix_bar_bend_matches_golden(goldens_script, golden_matrix_bend):
    _check(goldens_script, "matrix_bend", golden_matrix_bend)


def test_matrix_ucs_matches_golden(goldens_script):
    _check(goldens_script, "matrix_ucs")


@pytest.mark.slow
def test_table5_segment_bend_matches_golden(goldens_script, tmp_path):
    """The golden's run, with its outputs written: besides the golden quantities, a failed bar with a crack
    near midspan, the record and the VTK series."""
    rec = goldens_script.run_golden("segment_bend", out_dir=tmp_path)
    _check(goldens_script, "segment_bend", rec)
    assert rec.stiffness_definition == "load_pin_travel"
    assert rec.extra["stiffness_midspan_gauge_n_per_mm"] > rec.stiffness_n_per_mm
    assert len(rec.crack_path_mm) >= 3
    xs = np.array([p[0] for p in rec.crack_path_mm])
    ys = np.array([p[1] for p in rec.crack_path_mm])
    assert np.all(np.abs(xs - 15.0) < 12.5)                # inside the span
    assert np.all((ys >= 0) & (ys <= 6.0))                 # reference (undeformed) coordinates
    assert rec.extra["n_broken_bonds"] > 0
    assert (tmp_path / "result.json").is_file()
    assert (tmp_path / "dem_bend_particles.pvd").is_file() and (tmp_path / "dem_bend_bonds.pvd").is_file()
    assert len(list(tmp_path.glob("dem_bend_particles_*.vtp"))) >= 2
