"""The catalogue of mechanisms and the solver hooks that honour it (no full runs)."""

import numpy as np
import pytest

from cases import Grain, Layout, get_layout
from cases.mechanisms import (MECHANISMS, GRAIN_KEYS, MechanismError, apply_to_layout, clamping_pressure_mpa, dem_base,
                              dem_params, extend, fem_base, fem_params)
from compare.diagnose.runs import solver_params


@pytest.fixture(scope="module")
def fem_p():
    return solver_params("fem")


@pytest.fixture(scope="module")
def lay():
    return get_layout("mix:550=6,270=10,seed=77")


def test_catalogue_has_five_bounded_mechanisms():
    assert len(MECHANISMS) >= 5
    for m in MECHANISMS.values():
        assert 1 <= len(m.parameters) <= 2
        assert sum(p.fitted for p in m.parameters) == 1
        for p in m.parameters:
            assert p.lower < p.upper and p.lower <= p.default <= p.upper
        assert m.source and m.title


@pytest.mark.parametrize("name", list(MECHANISMS))
def test_null_value_is_the_baseline(name, lay, fem_p):
    ext = extend(lay, name, MECHANISMS[name].fitted.null, fem_base(fem_p))
    assert ext.layout == lay
    assert fem_params(fem_p, ext.levers) == fem_p
    assert ext.levers.fixture_compliance_factor == 0.0


@pytest.mark.parametrize("name", list(MECHANISMS))
def test_out_of_bounds_is_refused_with_the_field(name, lay, fem_p):
    p = MECHANISMS[name].fitted
    with pytest.raises(MechanismError, match=p.name):
        extend(lay, name, p.upper + 10.0, fem_base(fem_p))
    with pytest.raises(MechanismError, match="unknown parameter"):
        extend(lay, name, {"nope": 1.0}, fem_base(fem_p))


def test_unknown_mechanism():
    from cases.mechanisms import get_mechanism

    with pytest.raises(MechanismError, match="allowed"):
        get_mechanism("gremlins")


def test_clamping_pressure_rigid_inclusion_limit():
    # a rigid disc (E_d -> infinity) in a plane-stress plate: p = eps* E_m / (1 + nu_m)
    from cases.mechanisms import Base

    b = Base(16000.0, 0.3, 850.0, 1e15, 0.1, 600.0, 600.0, 1e7)
    assert clamping_pressure_mpa(0.01, b) == pytest.approx(0.01 * 16000.0 / 1.3, rel=1e-9)


def test_per_grain_signatures(lay, fem_p):
    base = fem_base(fem_p)
    size = extend(lay, "size_dependent_interface", 1.0, base)
    d = np.array([g.size_um for g in lay.grains])
    fn = np.array([g.props.get("itf_normal_factor", 1.0) for g in size.layout.grains])
    assert np.allclose(fn, (d / 550.0) ** -1.0)
    assert size.layout.content_hash() != lay.content_hash()  # the cache tells the extension apart
    face = extend(lay, "tensile_face_grains", 0.2, base)
    ymin = lay.vertices_mm()[:, :, 1].min(axis=1)
    hit = np.array([g.props.get("itf_normal_factor", 1.0) for g in face.layout.grains]) == 0.2
    assert np.array_equal(hit, ymin < 0.5)
    shear = extend(lay, "shear_weak_interface", 0.25, base)
    fs = [g.props.get("itf_shear_factor") for g in shear.layout.grains]
    assert fs == [pytest.approx(0.25 * base.normal_mpa / base.shear_mpa)] * lay.count


def test_halo_and_stiff_matrix_levers(lay, fem_p):
    base = fem_base(fem_p)
    h = extend(lay, "porous_halo", {"strength_factor": 0.5, "width_mm": 0.02}, base)
    assert h.levers.normal_factor[0] == pytest.approx(min(base.normal_mpa, 0.5 * base.matrix_ft_mpa) / base.normal_mpa)
    k = 1.0 / (1.0 / base.k_n_per_mm3 + 0.02 * (1 / 0.5 - 1.0) / base.matrix_e_mpa)  # series compliance
    assert fem_params(fem_p, h.levers)["interface"]["k_n_per_mm3"] == pytest.approx(k, rel=1e-12)
    s = extend(lay, "stiff_matrix", 4.0, base)
    p = fem_params(fem_p, s.levers)
    assert p["matrix"]["e_mpa"] == pytest.approx(4.0 * fem_p["matrix"]["e_mpa"])
    # the matrix bar (stiffness 4 k_m in the model) reads its apparent k_m through the fixture
    assert s.stiffness(4.0 * 9000.0, 9000.0) == pytest.approx(9000.0)


def test_dem_params_global_levers():
    p = solver_params("dem")
    level = p["levels"]["coarse"]
    lay = get_layout("matrix")
    ext = extend(lay, "stiff_matrix", 3.0, dem_base(level))
    q = dem_params(level, ext.levers)
    for fam in ("matrix", "boundary"):
        assert q[fam]["pb_modulus_pa"] == pytest.approx(3.0 * level[fam]["pb_modulus_pa"])
        assert q[fam]["contact_modulus_pa"] == pytest.approx(3.0 * level[fam]["contact_modulus_pa"])
    assert q["diamond"] == level["diamond"]


def test_fem_hook_sets_per_element_strengths(lay, fem_p):
    from fem.mesh import build_mesh
    from fem.operators import material_operators

    ext = extend(lay, "size_dependent_interface", 1.0, fem_base(fem_p))
    fmesh = build_mesh(ext.layout, "coarse")
    _, coh, _ = material_operators(fmesh, fem_p, ext.layout)
    g = fmesh.interface.grain
    d = np.array([gr.size_um for gr in lay.grains])[g]
    n0 = fem_p["interface"]["normal_strength_mpa"]
    assert coh.law.normal_strength_mpa.shape == (len(g), 1)
    assert np.allclose(coh.law.normal_strength_mpa[:, 0], n0 * (d / 550.0) ** -1.0)
    # without props: the scalar law, unchanged
    _, coh0, _ = material_operators(build_mesh(lay, "coarse"), fem_p, lay)
    assert coh0.law.normal_strength_mpa == n0
    # a stronger grain needs a larger opening before damage
    dn = np.full((len(g), 2), 1.05 * n0 / fem_p["interface"]["k_n_per_mm3"])
    dmg = coh.law.trial_damage(dn, np.zeros_like(dn))
    small = d < 550.0  # factor (270 / 550)^-1 = 2.04: still elastic
    assert np.all(dmg[small] == 0.0) and np.all(dmg[~small] > 0.0)


def test_props_round_trip_and_keys():
    g = Grain(1.0, 1.0, 550.0, 0.0, {"itf_normal_factor": 0.5})
    lay = Layout(grains=(Grain(5.0, 3.0, 550.0),))
    from cases.mechanisms import Levers

    out = apply_to_layout(lay, Levers(np.array([0.5]), np.array([1.0])))
    assert out.grains[0].props == {"itf_normal_factor": 0.5}
    assert Layout.from_dict(out.to_dict()) == out
    assert set(GRAIN_KEYS) >= set(g.props)


def test_dem_hook_adds_boundary_families(fem_p):
    """dem.mechanisms: per-grain factors become extra boundary families with scaled strengths."""
    from cases import Specimen
    from cases import generators as G
    from dem.mechanisms import family_kind, grain_factor_families
    from dem.model import build_model
    from dem.params import TABLE_COLUMNS, family_table

    level = solver_params("dem")["levels"]["coarse"]
    sp = Specimen(length_mm=6.0, height_mm=3.0, span_mm=5.0, pin_radius_mm=0.5)
    lay = G.mixed({550.0: 2, 270.0: 2}, seed=5, specimen=sp)
    ext = extend(lay, "size_dependent_interface", 1.0, dem_base(level))
    model = build_model(ext.layout, "coarse", 0)
    bfam0 = model.bfam.copy()
    table0 = family_table(level)
    table = grain_factor_families(model, table0, ext.layout)
    assert np.array_equal(family_kind(model.bfam), bfam0)  # every bond keeps its kind
    assert table.shape[0] > 3 and np.array_equal(table[:3], table0)
    ts, ss = TABLE_COLUMNS.index("pb_tensile_pa"), TABLE_COLUMNS.index("pb_shear_pa")
    for b in np.flatnonzero(model.bfam >= 3):
        g = max(model.grain[model.bi[b]], model.grain[model.bj[b]])
        f = (lay.grains[g].size_um / 550.0) ** -1.0
        assert table[model.bfam[b], ts] == pytest.approx(f * table0[2, ts])
        assert table[model.bfam[b], ss] == pytest.approx(f * table0[2, ss])
        assert np.array_equal(np.delete(table[model.bfam[b]], [ts, ss, 8, 9]), np.delete(table0[2], [ts, ss, 8, 9]))
    # the baseline layout: nothing changes
    m0 = build_model(lay, "coarse", 0)
    assert grain_factor_families(m0, table0, lay) is table0 and np.array_equal(m0.bfam, bfam0)
