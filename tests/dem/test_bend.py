"""Three-point bend: elastic stiffness against Timoshenko, the record, the loading-rate check."""

import math

import numpy as np
import pytest

from cases import get_layout
from dem import params as P
from dem.api import run
from dem.virtual.bend import BendProtocol, gauge_stiffness_elastic, modulus_from_line_stiffness, timoshenko_line_stiffness
from dem.virtual.compression import CompressionProtocol


@pytest.mark.slow
def test_elastic_beam_stiffness_matches_timoshenko(start_params):
    """Matrix bar, unbreakable bonds, 0.8 mm pin travel. E and nu of the packing from an elastic
    compression of a 6 x 6 mm box of the same packing statistics. The midspan-gauge stiffness, fitted
    over gauge deflections 0.25-0.65 mm (past the start-up transient), against Timoshenko.

    Measured (coarse, seed 0): DEM 5.7 kN/mm against Timoshenko 7.03 kN/mm, ratio 0.81. The DEM beam
    is softer: the discs' layer at the free faces is less coordinated than the bulk and carries the
    largest bending stress, and the compression E comes from a different box. Accepted band
    0.70-1.05 of Timoshenko; a change of the contact or bond stiffness laws moves it out."""
    doc = P.unbreakable(start_params)
    comp = run("matrix", test="compression", params=doc, progress=False, vtk=False,
               protocol=CompressionProtocol(max_strain=0.004))
    bend = run("matrix", test="bend", params=doc, progress=False, vtk=False,
               protocol=BendProtocol(max_travel_mm=0.8))
    spec = get_layout("matrix").specimen
    k_line = timoshenko_line_stiffness(comp.e_gpa * 1e9, comp.nu, spec.span_mm * 1e-3, spec.height_mm * 1e-3)
    k_theory = k_line * 1e-6 * spec.thickness_mm          # N per mm of deflection on a bar thickness_mm wide
    k_gauge = gauge_stiffness_elastic(bend)
    assert bend.stiffness_definition == "load_pin_travel"
    assert bend.stiffness_n_per_mm < k_gauge               # pin travel includes the indentation at the pins
    assert 0.70 < k_gauge / k_theory < 1.05, (k_gauge, k_theory, comp.e_gpa, comp.nu)


def test_timoshenko_inverse():
    k = timoshenko_line_stiffness(13.8e9, 0.2, 0.025, 0.006)
    assert modulus_from_line_stiffness(k, 0.2, 0.025, 0.006) == pytest.approx(13.8e9, rel=1e-12)
    # slender limit: bending term only, k = 48 E I / L^3
    k_slender = timoshenko_line_stiffness(1e9, 0.3, 1.0, 0.001)
    assert k_slender == pytest.approx(48 * 1e9 * 1e-9 / 12, rel=1e-4)
