"""The check before the union: analytic cases on a tube, and the same sample as the assembly alone."""

import numpy as np
import trimesh

from synva_lite import generate_sample
from synva_lite.dataset.index import _sac_elsewhere
from synva_lite.procedural.aneurysm import stretched_sphere
from synva_lite.procedural.placement_check import placement_problems, sac_split

# a closed tube of radius 1 along z, 10 long; the ostium at (1, 0, 0) with the outward normal +x
TUBE = trimesh.creation.cylinder(radius=1.0, height=10.0, sections=96)
P, N = np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])


def test_a_small_sac_meets_the_tube_in_one_neck():
    sac = stretched_sphere(P, 0.6, N, 0.0)
    assert sac_split(TUBE, sac) == (1, 1)
    assert placement_problems(TUBE, sac) == []


def test_a_long_narrow_sac_comes_out_of_the_opposite_wall():
    # semi-axis 0.6 * (1 + 3) = 2.4 along x: from x = 1 it reaches x = -1.4, past the far wall at -1,
    # and 0.6 across, so it does not wrap around the tube
    sac = stretched_sphere(P, 0.6, N, 3.0)
    assert sac_split(TUBE, sac) == (2, 1)
    (msg,) = placement_problems(TUBE, sac)
    assert "2 sac regions" in msg and _sac_elsewhere(msg)


def test_a_large_sac_swallows_the_tube():
    # radius 2.5 about (1, 0, 0): the farthest point of the cross-section, (-1, 0, 0), is 2 away, so the
    # tube enters and leaves the sphere through two separate caps
    sac = stretched_sphere(P, 2.5, N, 0.0)
    assert sac_split(TUBE, sac) == (1, 2)
    (msg,) = placement_problems(TUBE, sac)
    assert "2 ostium rings (expected 1)" in msg and _sac_elsewhere(msg)


def test_a_sac_away_from_the_tube_or_inside_it_is_refused():
    assert sac_split(TUBE, stretched_sphere([4.0, 0, 0], 0.5, N, 0.0)) == (1, 0)
    assert sac_split(TUBE, stretched_sphere([0.0, 0, 0], 0.5, N, 0.0)) == (0, 1)
    assert placement_problems(TUBE, stretched_sphere([4.0, 0, 0], 0.5, N, 0.0))
    assert placement_problems(TUBE, stretched_sphere([0.0, 0, 0], 0.5, N, 0.0))


def test_the_check_changes_no_sample():
    """Seed 2's first two draws swallow the vessel: the check rejects them before the union, the
    assembly alone rejects the same draws after it, and the third draw gives the same sample."""
    new = generate_sample(seed=2, morphology=False)
    old = generate_sample(seed=2, morphology=False, precheck=False)
    for k in ("vertices", "faces", "labels"):
        assert np.array_equal(getattr(new, k), getattr(old, k)), k
    rn, ro = new.meta["attempts"]["rejected"], old.meta["attempts"]["rejected"]
    assert [(r["vessel_attempt"], r["aneurysm_attempt"]) for r in rn] == \
        [(r["vessel_attempt"], r["aneurysm_attempt"]) for r in ro] == [(0, 0), (0, 1)]
    assert all(r["problems"][0].startswith("before the union") for r in rn)
    assert all(any(_sac_elsewhere(p) for p in r["problems"]) for r in ro)
    assert "precheck" in new.meta["timings_seconds"] and "precheck" not in old.meta["timings_seconds"]
