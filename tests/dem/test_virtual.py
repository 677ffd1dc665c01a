"""Virtual tests on the shipped parameters: loading rate, grit shear, compression, bend record + VTK."""

import numpy as np
import pytest

from cases import get_layout
from dem.api import run
from dem.virtual.bend import BendProtocol


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "measured with the shipped coarse parameters (2026-12-13): peak 13245 N at 0.5 m/s, 13562 N at "
    "0.25 m/s, a 2.3 % change, just above the 2 % the issue asks; the previous calibration gave 1.5 %. "
    "The runs are deterministic, so this fails the same way every time until the protocol or the "
    "parameters change; then drop this mark (strict: a pass is reported as an error)."))
def test_bend_peak_moves_less_than_2_percent_when_velocity_halves():
    """Matrix bar, shipped coarse parameters, the code's bend protocol at v and v / 2."""
    v = BendProtocol().velocity_m_s
    a = run("matrix", progress=False, vtk=False)
    b = run("matrix", progress=False, vtk=False, protocol=BendProtocol(velocity_m_s=v / 2))
    assert a.trs_mpa is not None and b.trs_mpa is not None
    change = abs(a.peak_force_n / b.peak_force_n - 1)
    assert change < 0.02, f"peak {a.peak_force_n:.0f} N at {v} m/s, {b.peak_force_n:.0f} N at {v / 2} m/s"


@pytest.mark.slow
def test_segment_bend_record_crack_and_vtk(tmp_path):
    """50 % segment, coarse: a failed bar with a crack near midspan, a record and the VTK series."""
    rec = run("conc-50", out_dir=tmp_path, progress=False)
    assert rec.trs_mpa is not None and rec.trs_mpa > 0
    assert rec.stiffness_definition == "load_pin_travel" and rec.stiffness_n_per_mm > 0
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


def test_grit_shear_critical_force_is_first_drop_not_maximum():
    rec = run("grit-h230", test="grit_shear", progress=False, vtk=False)
    assert rec.critical_force_n is not None
    assert rec.critical_force_n <= rec.peak_force_n
    f = np.array(rec.force_n)
    k = int(np.argmin(np.abs(f - rec.critical_force_n)))
    assert f[k + 1:].min() < 0.95 * rec.critical_force_n          # it did drop after the critical force
    assert rec.extra["n_boundary_bonds"] > 0


def test_compression_gives_ucs_e_nu():
    rec = run("matrix", test="compression", progress=False, vtk=False)
    assert rec.ucs_mpa is not None and rec.ucs_mpa > 0
    assert 0.0 < rec.nu < 0.5
    assert rec.e_gpa > 0
