"""Held-out ostia evaluation: Chamfer distance, stitched success, summaries, the P1 and A2 methods."""

import numpy as np
import pytest
import trimesh

from synva_lite import generate_sample
from synva_lite.evaluation import sacs as E
from synva_lite.errors import SynVAGenerationError


@pytest.fixture(scope="module")
def sample():
    return generate_sample(seed=1)


@pytest.fixture(scope="module")
def case(sample):
    return E.HeldOutCase.from_sample(sample, "seed1")


def test_chamfer_is_zero_on_itself_and_the_gap_for_a_moved_plane_and_concentric_spheres():
    m = trimesh.creation.box((1.0, 1.0, 1e-9))
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    assert E.chamfer(v, f, v, f, n_points=4000) < 0.02  # two samplings of one surface
    moved = np.asarray(m.vertices) + [0, 0, 0.3]  # the same square, 0.3 above: every nearest distance is 0.3
    assert E.chamfer(v, f, moved, f, n_points=4000) == pytest.approx(0.3, abs=0.02)
    # concentric spheres of radii 1 and 1.5: every point's nearest point on the other lies 0.5 away
    inner, outer = trimesh.creation.icosphere(4, radius=1.0), trimesh.creation.icosphere(4, radius=1.5)
    d = E.chamfer(inner.vertices, inner.faces, outer.vertices, outer.faces, n_points=4000)
    assert d == pytest.approx(0.5, abs=0.02)


def test_the_true_sac_is_a_success_with_zero_differences(case):
    row = E.evaluate_case(case, lambda c, rng: (c.sac_vertices, c.sac_faces), name="truth")
    assert row["success"], row["error"]
    assert max(row[f"d_{k}"] for k in E.SAC_PARAMETERS) < 1e-9
    assert row["chamfer"] < 0.02


def test_a_failing_method_is_a_failure_with_its_reason(case):
    def broken(c, rng):
        raise SynVAGenerationError("no sac today")

    row = E.evaluate_case(case, broken, name="broken")
    assert not row["success"] and "no sac today" in row["error"]
    # a sac far from the ostium does not stitch into a valid sample
    far = E.evaluate_case(case, lambda c, rng: (c.sac_vertices * 0.2 + 0.7, c.sac_faces), name="far")
    assert not far["success"]


def test_summary_counts_success_rates_and_the_common_subset(case):
    rows = [E.evaluate_case(case, lambda c, rng: (c.sac_vertices, c.sac_faces), name="a"),
            {"method": "b", "case": "seed1", "success": False, "error": "x"},
            {"method": "a", "case": "other", "success": False, "error": "x"}]
    t = E.summarise(rows)
    assert t.loc["a", "success_rate"] == 0.5 and t.loc["a", "n"] == 1 and t.loc["b", "success_rate"] == 0.0
    assert E.common_successes(rows, ["a"]) == {"seed1"} and E.common_successes(rows, ["a", "b"]) == set()


def test_p1_method_grows_a_sac_at_the_true_ostium(case, sample):
    row = E.evaluate_case(case, E.p1_method(), name="P1", rng=0)
    assert row["success"], row["error"]
    o = case.edit_ostium()
    # independent references: the contour radius against the disc of the ostium's projected area
    # (the morphology's A_O2, from the ring by another route; the ring is not a circle), and the local
    # vessel radius between the thinnest and the thickest vessel radius P1 drew (normalised units)
    assert o.contour_radius == pytest.approx(np.sqrt(sample.morphology["A_O2"] / np.pi), rel=0.2)
    scale = sample.meta["normalization"]["scale"]
    radii = [sample.meta["vessel_draws"][k] / 2 / scale for k in ("d0", "d1", "d2")]
    assert min(radii) < o.vessel_radius < max(radii)
    assert o.normal @ np.asarray(sample.ostium["normal"]) > 0.99
