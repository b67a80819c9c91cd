"""The local vessel radius: distance to the centerline, checked against the inscribed ball."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from synva_lite import SynVAInputError, generate_sample
from synva_lite import editing as E
from synva_lite.editing.vessel_radius import centerline_radius, vessel_centerline, vessel_radius_at


def test_centerline_radius_is_the_point_to_polyline_distance():
    seg = (np.array([[0.0, 0, 0], [10.0, 0, 0]]), np.array([[10.0, 0, 0], [10.0, 5, 0]]))
    assert centerline_radius(seg, [3.0, 2.0, 0.0]) == pytest.approx(2.0)
    assert centerline_radius(seg, [-1.0, 0.0, 0.0]) == pytest.approx(1.0)  # beyond the first end
    assert centerline_radius(seg, [12.0, 7.0, 0.0]) == pytest.approx(np.hypot(2, 2))  # beyond the last end
    assert centerline_radius(seg, [11.0, 2.5, 0.0]) == pytest.approx(1.0)  # nearest the second segment
    # brute force: densely sampled polyline
    rng = np.random.default_rng(0)
    dense = np.vstack([np.linspace(a, b, 2001) for a, b in zip(*seg)])
    for p in rng.normal(5.0, 4.0, size=(20, 3)):
        assert centerline_radius(seg, p) == pytest.approx(np.linalg.norm(dense - p, axis=1).min(), abs=5e-3)


@pytest.mark.parametrize("seed", [1, 4, 7])
def test_at_p1_apexes_the_centerline_radius_is_near_the_truth_and_the_ball_is_small(seed):
    """P1's bifurcation ostium knows its truth (the mean child radius); seed 7 is where the ball
    was worst (0.49 of the truth, benchmarks/bench_editing.py)."""
    s = generate_sample(seed, strategy="bifurcation", keep_parts=True)
    ost, m = s.parts["ostium"], s.parts["vessel"].mesh
    vid = int(np.argmin(np.linalg.norm(np.asarray(m.vertices) - ost.point, axis=1)))
    o = E.place_ostium(m, vid)
    info = o.info["radius"]
    # near the truth (P1's mean child radius at the apex)
    assert 0.7 * ost.vessel_radius < o.vessel_radius < 1.15 * ost.vessel_radius
    if seed == 7:
        assert info["method"] == "centerline" and info["ball_radius"] < 0.6 * ost.vessel_radius
    ball = E.place_ostium(m, vid, centerline=None)
    assert ball.info["radius"]["method"] == "ball" and ball.vessel_radius == pytest.approx(info["ball_radius"])


def test_the_ball_is_kept_where_the_centerline_is_inconsistent_or_missing():
    tube = trimesh.creation.cylinder(radius=1.5, height=20.0, sections=128)
    v, f = trimesh.remesh.subdivide_to_size(tube.vertices, tube.faces, max_edge=0.2)
    side = np.abs(v[:, 2]) < 9.999
    v[side, :2] *= 1.5 / np.linalg.norm(v[side, :2], axis=1, keepdims=True)
    m = trimesh.Trimesh(v, f, process=False)
    p, inward = np.array([1.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    axis = (np.array([[0.0, 0, -10]]), np.array([[0.0, 0, 10]]))
    r, info = vessel_radius_at(m, p, inward, centerline=axis)
    assert info["centerline_radius"] == pytest.approx(1.5) and r == pytest.approx(1.5, rel=0.02)
    far = (axis[0] + [-10.0, 0, 0], axis[1] + [-10.0, 0, 0])  # a centerline 11.5 away: a missed branch
    r, info = vessel_radius_at(m, p, inward, centerline=far)
    assert info["method"] == "ball" and "ball radii" in info["reason"]
    assert r == pytest.approx(1.5, rel=0.02)  # the inscribed ball of a tube of radius 1.5
    near = (axis[0] + [1.0, 0, 0], axis[1] + [1.0, 0, 0])  # 0.5 away: nearer than the inscribed ball allows
    r, info = vessel_radius_at(m, p, inward, centerline=near)
    assert info["method"] == "ball" and r == pytest.approx(1.5, rel=0.02)
    # no centerline can be extracted from a sphere: the ball, with the reason
    sphere = trimesh.creation.icosphere(3, radius=2.0)
    seg, reason = vessel_centerline(sphere)
    assert seg is None and "centerline extraction failed" in reason
    r, info = vessel_radius_at(sphere, sphere.vertices[0], -sphere.vertices[0], centerline="auto")
    assert info["method"] == "ball" and info["reason"] == reason and r == pytest.approx(2.0, rel=0.01)
    with pytest.raises(SynVAInputError, match="centerline must be"):
        vessel_radius_at(m, p, inward, centerline="yes")
