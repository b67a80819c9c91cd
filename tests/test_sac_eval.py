"""Held-out ostia evaluation: Chamfer distance, stitched success, summaries, the P1 and A2 methods."""

import numpy as np
import pytest
import trimesh

from synva_lite import generate_sample
from synva_lite import sac_eval as E
from synva_lite.errors import SynVAGenerationError


@pytest.fixture(scope="module")
def case():
    return E.HeldOutCase.from_sample(generate_sample(seed=1), "seed1")


def test_chamfer_is_zero_on_itself_and_the_shift_for_a_moved_plane():
    m = trimesh.creation.box((1.0, 1.0, 1e-9))
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    assert E.chamfer(v, f, v, f, n_points=4000) < 0.02  # two samplings of one surface
    big = trimesh.creation.box((1.0, 1.0, 1e-9))
    bv = np.asarray(big.vertices) + [0, 0, 0.3]
    assert E.chamfer(v, f, bv, np.asarray(big.faces), n_points=4000) == pytest.approx(0.3, abs=0.02)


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


def test_p1_method_grows_a_sac_at_the_true_ostium(case):
    row = E.evaluate_case(case, E.p1_method(), name="P1", rng=0)
    assert row["success"], row["error"]
    o = case.edit_ostium()
    assert o.radius > 0 and o.local_radius > 0 and np.allclose(np.linalg.norm(o.normal), 1.0)
