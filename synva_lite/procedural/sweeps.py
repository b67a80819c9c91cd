"""Parameter-space explorations: one seed, one parameter varied (the paper's PSE figures).

Each stage draws from its own random stream (``_rng.py``), so fixing one sampling interval to a
single value changes only what depends on it: the vessel of an aneurysm sweep stays the same.
"""

from __future__ import annotations

from ..params import override

#: the paper's Figure PSEVessel: sampling intervals of the centerlines, each fixed in turn
VESSEL_SWEEPS = {
    "d0": (2.0, 3.0, 4.0),
    "a": (0.1, 0.5, 0.9),
    "n_control": (5, 7, 9),
    "jitter": (0.7, 1.2, 1.7),
    "length": (6.0, 10.0, 14.0),
}

#: the paper's Figure PSEAneurysm: sac radius factor, stretch, noise iterations, bleb. The radius
#: sweep stops at 1.8: with the paper's placement (the sphere centred on the wall) a sac of exactly
#: 2 local radii always reaches the far wall, so every draw of it is rejected.
ANEURYSM_SWEEPS = {
    "radius_factor": (0.8, 1.3, 1.8),
    "stretch": (0.0, 0.35, 0.7),
    "noise.iterations": (0, 2, 4),
    "p_bleb": (0.0, 1.0),
}


def vessel_sweep(name: str, values, *, seed: int = 3, params=None):
    """Healthy vessels with ``centerlines.<name>`` fixed to each value.

    Parameters
    ----------
    name : str
        A ``CenterlineParams`` field.
    values : sequence
    seed : int
    params : VesselParams, optional

    Returns
    -------
    list of (value, HealthyVessel)
    """
    from .vessel import VesselParams, generate_vessel

    base = VesselParams() if params is None else params
    out = []
    for val in values:
        p = override(base, **{f"centerlines.{name}": (val, val)})
        out.append((val, generate_vessel(seed=seed, params=p)))
    return out


def aneurysm_sweep(name: str, values, *, seed: int = 0, strategy: str = "curvature", params=None):
    """Samples with ``aneurysm.<name>`` fixed to each value (same vessel, same ostium).

    Parameters
    ----------
    name : str
        An ``AneurysmParams`` field.
    values : sequence
    seed : int
    strategy : {"bifurcation", "curvature"}
    params : SampleParams, optional

    Returns
    -------
    list of (value, SynVASample)
    """
    from .assemble import SampleParams, generate_sample

    base = SampleParams() if params is None else params
    out = []
    for val in values:
        v = (val, val) if name in ("radius_factor", "stretch", "bleb_radius_factor", "bleb_stretch") else val
        p = override(base, **{f"aneurysm.{name}": v, "ostium.strategy": strategy})
        out.append((val, generate_sample(seed=seed, params=p, keep_parts=True)))
    return out


def ostium_cases(*, seed: int = 0, params=None):
    """The three cases of the paper's Figure PSEOstium on one vessel.

    Parameters
    ----------
    seed : int
    params : SampleParams, optional

    Returns
    -------
    dict
        ``{"bifurcation": sample, "curvature, outward": sample, "curvature, inward": sample}``.
    """
    from .assemble import SampleParams, generate_sample

    base = SampleParams() if params is None else params
    cases = {"bifurcation": {"ostium.strategy": "bifurcation"},
             "curvature, outward": {"ostium.strategy": "curvature", "ostium.p_outward": 1.0},
             "curvature, inward": {"ostium.strategy": "curvature", "ostium.p_outward": 0.0}}
    return {k: generate_sample(seed=seed, params=override(base, **ch), keep_parts=True) for k, ch in cases.items()}


__all__ = ["VESSEL_SWEEPS", "ANEURYSM_SWEEPS", "vessel_sweep", "aneurysm_sweep", "ostium_cases"]
