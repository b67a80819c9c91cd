"""SynVA-A1 at small scale: a conditional GHD-VAE over fitted sacs, and a generator for editing.

The paper's A1 (Appendix SynVA-A1) conditions on the local vessel patch, the ostium ring and
parameters and nine morphological descriptors; it is trained for 4,000 epochs on 530 real cases.
Here, so that it trains on 2 CPU cores in a minute:

- the condition is the nine descriptors (A_A, V_A, A_CH, V_CH, D_max, H_max, W_max, H_ortho,
  W_ortho) in ostium-radius units (so that they describe shape, not size) plus the log ostium radius;
- the target is the fitted GHD vector (k x 3 coefficients and the log scale), standardised;
- the loss keeps the paper's groups: posterior reconstruction (coefficient MSE 1, scale Huber 1,
  vertex MSE 250), KL (0.01, warm-up, free bits 0.02), the side term (2: the sac centre must lie
  on the aneurysm side of the ostium plane) and prior-path calibration (Huber 0.25 to the paired
  target, batch mean 0.25 and standard deviation 8 against the targets);
- switchable (``A1Params.paper()`` turns them all on, with the paper's latent size 108): the
  vessel--ostium condition branch (the local vessel patch of ``patch_points`` points by farthest-point
  sampling, a PointNet MLP with max pooling; the ostium parameters, log radius and eccentricity, in a
  small MLP; the ordered ring resampled to 20 points in another; fused to 96 dimensions and joined
  with the descriptors before the 64-dimensional condition embedding), and the geometric interface
  losses (attachment 5, sac centre 10, opening centre 10, beside the side term 2).

:class:`A1Generator` plugs into :func:`synva_lite.editing.add_aneurysm` as ``generator=``. This module
holds the parameters, the networks, the condition features and the generator; fitting and training
are in :mod:`synva_lite.a1.train`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .._optional import require
from ..errors import SynVAInputError, check_int
from .ghd import decode, rotation_to_z
from .._rng import as_generator

torch = require("torch")
nn = torch.nn

CONDITION = ("A_A", "V_A", "A_CH", "V_CH", "D_max", "H_max", "W_max", "H_ortho", "W_ortho")
_DIM = {"A_A": 2, "V_A": 3, "A_CH": 2, "V_CH": 3, "D_max": 1, "H_max": 1, "W_max": 1, "H_ortho": 1, "W_ortho": 1}



@dataclass(frozen=True)
class A1Params:
    """Settings of :func:`~synva_lite.a1.train.prepare_cases` and :func:`~synva_lite.a1.train.train_a1`.

    Attributes
    ----------
    k : int
        Graph-harmonic modes (the paper's 144).
    n_lat, n_lon : int
        Latitude rings and rim vertices of the canonical hemisphere mesh.
    fit_iterations : int
        Adam steps per GHD fit (the paper runs 4,000 epochs per case on a GPU).
    latent, hidden, cond_embed : int
        VAE latent size (the paper's 108; 16 for a few dozen cases), hidden width, condition embedding.
    epochs, lr, kl_warmup : int, float, int
        Full-batch VAE epochs, AdamW learning rate, KL warm-up epochs.
    vessel_branch : bool
        Condition on the local vessel patch, the ostium parameters and the ordered ring (the
        training sacs then need their vessel: 4-tuples, see :func:`~synva_lite.a1.train.prepare_cases`).
    geo_losses : bool
        The attachment, sac-centre and opening-centre losses (weights 5, 10, 10).
    patch_points, patch_radius : int, float
        Vessel-patch size (the paper's 256) and neighbourhood radius in ostium radii.
    seed : int
        Seeds the fits and the VAE.
    threads : int
        torch CPU threads, set explicitly: float sums depend on the thread count, so the same
        seed gives the same model only with the same count (``OMP_NUM_THREADS`` does not matter).
    """

    k: int = 144
    n_lat: int = 10
    n_lon: int = 32
    fit_iterations: int = 300
    latent: int = 16
    hidden: int = 256
    cond_embed: int = 64
    epochs: int = 600
    lr: float = 1e-3
    kl_warmup: int = 150
    vessel_branch: bool = False
    geo_losses: bool = False
    patch_points: int = 256
    patch_radius: float = 3.0
    seed: int = 0
    threads: int = 2

    @classmethod
    def paper(cls, **kw) -> "A1Params":
        """Every part of the paper's SynVA-A1: vessel branch, geometric losses, latent 108."""
        return cls(**{"vessel_branch": True, "geo_losses": True, "latent": 108, **kw})

    def __post_init__(self):
        check_int("k", self.k, lo=3)
        check_int("latent", self.latent, lo=1)
        check_int("epochs", self.epochs, lo=1)
        check_int("fit_iterations", self.fit_iterations, lo=1)
        check_int("threads", self.threads, lo=1)


class _Res(nn.Module):
    def __init__(self, h):
        super().__init__()
        self.f = nn.Sequential(nn.Linear(h, h), nn.SiLU(), nn.Linear(h, h))

    def forward(self, x):
        return x + self.f(x)


RING_POINTS = 20


class VesselOstiumNet(nn.Module):
    """The paper's vessel--ostium feature: PointNet over the patch, MLPs over the ostium parameters
    and the flattened 20-point ring, fused to 96 dimensions.

    Parameters
    ----------
    out : int
        The fused feature size (96).
    """

    def __init__(self, out: int = 96):
        super().__init__()
        self.patch = nn.Sequential(nn.Linear(3, 64), nn.SiLU(), nn.Linear(64, 128))
        self.ostium = nn.Sequential(nn.Linear(2, 32), nn.SiLU())
        self.ring = nn.Sequential(nn.Linear(3 * RING_POINTS, 64), nn.SiLU())
        self.fuse = nn.Sequential(nn.Linear(128 + 32 + 64, out), nn.SiLU())

    def forward(self, patch, oparams, ring):
        """The fused feature of a batch.

        Parameters
        ----------
        patch : (B, P, 3) tensor
        oparams : (B, 2) tensor
        ring : (B, 20, 3) tensor
            As :func:`vessel_condition` gives them.

        Returns
        -------
        (B, out) tensor
        """
        f = self.patch(patch).amax(dim=1)
        return self.fuse(torch.cat([f, self.ostium(oparams), self.ring(ring.flatten(1))], 1))


class _Cond(nn.Module):
    def __init__(self, c_dim, cond_embed, vessel: bool):
        super().__init__()
        self.vessel = VesselOstiumNet() if vessel else None
        self.proj = nn.Sequential(nn.Linear(c_dim + (96 if vessel else 0), cond_embed), nn.SiLU())

    def forward(self, c, extra=None):
        if self.vessel is not None:
            if extra is None:
                raise SynVAInputError("this A1 model conditions on the vessel: pass its patch, ostium and ring")
            c = torch.cat([self.vessel(*extra), c], 1)
        return self.proj(c)


class CondGHDVAE(nn.Module):
    """Encoder and decoder: a linear input projection and one residual MLP block each.

    Parameters
    ----------
    x_dim : int
        GHD coefficients per case (3 x modes).
    c_dim : int
        Condition size (nine descriptors and the log radius).
    latent, hidden, cond_embed : int
    vessel : bool
        Add the :class:`VesselOstiumNet` branch to the condition.
    """

    def __init__(self, x_dim: int, c_dim: int, *, latent: int = 16, hidden: int = 256, cond_embed: int = 64,
                 vessel: bool = False):
        super().__init__()
        self.cond = _Cond(c_dim, cond_embed, vessel)
        self.enc = nn.Sequential(nn.Linear(x_dim + cond_embed, hidden), nn.SiLU(), _Res(hidden), nn.SiLU(),
                                 nn.Linear(hidden, 2 * latent))
        self.dec = nn.Sequential(nn.Linear(latent + cond_embed, hidden), nn.SiLU(), _Res(hidden), nn.SiLU(),
                                 nn.Linear(hidden, x_dim))
        self.latent = latent

    def encode(self, x, c, extra=None):
        """The posterior's mean and log variance.

        Parameters
        ----------
        x : (B, x_dim) tensor
            Normalised GHD coefficients.
        c : (B, c_dim) tensor
            Normalised conditions.
        extra : tuple of tensors, optional
            The vessel branch's inputs.

        Returns
        -------
        mu, logvar : (B, latent) tensors
        """
        mu, logvar = self.enc(torch.cat([x, self.cond(c, extra)], 1)).chunk(2, dim=1)
        return mu, logvar.clamp(-10, 10)

    def decode(self, z, c, extra=None):
        """Normalised GHD coefficients from latent codes under a condition.

        Parameters
        ----------
        z : (B, latent) tensor
        c : (B, c_dim) tensor
        extra : tuple of tensors, optional

        Returns
        -------
        (B, x_dim) tensor
        """
        return self.dec(torch.cat([z, self.cond(c, extra)], 1))


def sac_condition(aligned, morphology_physical) -> np.ndarray:
    """The condition vector of one case: nine descriptors in ostium-radius units and log radius.

    Parameters
    ----------
    aligned : synva_lite.a1.ghd.Aligned
        The case in the ostium frame (its scale ``s`` is the ostium radius).
    morphology_physical : dict
        The sac's parameters in the vessel's units.

    Returns
    -------
    (10,) float
    """
    s = aligned.s
    return np.array([morphology_physical[k] / s ** _DIM[k] for k in CONDITION] + [np.log(s)], dtype=np.float64)


def _ordered_ring(ring_xyz, n: int) -> np.ndarray:
    """A ring (frame coordinates) resampled by arc length to ``n`` points, counter-clockwise about
    +z, starting at the point nearest the +x direction (a canonical order for a flattened MLP input)."""
    r = np.asarray(ring_xyz, float)
    ang = np.arctan2(r[:, 1], r[:, 0])
    if np.sum(np.sin(np.diff(np.unwrap(ang)))) < 0:  # clockwise -> reverse
        r = r[::-1]
        ang = ang[::-1]
    r = np.roll(r, -int(np.argmin(np.abs(ang))), axis=0)
    closed = np.vstack([r, r[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    t = np.concatenate([[0], np.cumsum(seg)])
    q = np.linspace(0, t[-1], n, endpoint=False)
    return np.column_stack([np.interp(q, t, closed[:, j]) for j in range(3)])


def vessel_condition(ring_frame, vessel_frame, params: "A1Params") -> dict:
    """The vessel--ostium inputs of one case, all in the ostium frame (ring radius 1).

    ``patch`` (patch_points, 3): farthest-point samples of the vessel points within
    ``patch_radius`` of the ostium centre (all vessel points when fewer than ``patch_points`` lie
    there; repeated when the vessel has fewer); ``oparams``: log ring radius is 0 in the frame, so
    the two numbers are the ring's eccentricity and its out-of-plane spread; ``ring``: 20 ordered
    points; ``attach``: 64 ordered points (the attachment samples of the interface loss).

    Parameters
    ----------
    ring_frame : (k, 3) float
        The ostium ring in the ostium frame.
    vessel_frame : (n, 3) float
        Vessel surface points in the same frame.
    params : A1Params
        ``patch_points``, ``patch_radius``.

    Returns
    -------
    dict
        ``patch``, ``oparams``, ``ring``, ``attach``.
    """
    from ..geometry.sampling import farthest_points

    ring = np.asarray(ring_frame, float)
    vp = np.asarray(vessel_frame, float)
    near = vp[np.linalg.norm(vp, axis=1) <= params.patch_radius]
    pool = near if len(near) >= params.patch_points else vp
    idx = farthest_points(pool, params.patch_points)
    patch = pool[np.resize(idx, params.patch_points)]
    ev = np.sort(np.linalg.eigvalsh(np.cov(ring[:, :2].T)))[::-1]
    ecc = float(1.0 - np.sqrt(max(ev[1], 0.0) / max(ev[0], 1e-12)))
    return {"patch": patch, "oparams": np.array([ecc, float(ring[:, 2].std())]),
            "ring": _ordered_ring(ring, RING_POINTS), "attach": _ordered_ring(ring, 64)}


class A1Generator:
    """Samples open aneurysm sacs for an ostium (the ``generator`` interface of editing).

    ``gen(ostium, rng)`` returns ``(vertices, faces)`` in the vessel's coordinates: a latent code
    from the standard normal prior is decoded under the condition (a training case's shape
    descriptors, drawn with ``rng``, unless ``morphology`` is given: a dict of the nine descriptors
    in the vessel's units, as :func:`~synva_lite.morphology.morphology_of_open_surface` gives them;
    and the ostium's contour radius), and the sac is placed with its rim on the contour.

    Parameters
    ----------
    model : CondGHDVAE
    canonical_vertices, canonical_faces : arrays
        The canonical open sac the GHD basis lives on.
    rim : (r,) int
        Its boundary loop.
    basis : (n, modes) float
        The graph-harmonic basis.
    stats : dict
        Normalisation of coefficients and conditions.
    conditions : (N, c) float
        The training cases' conditions (drawn from when no morphology is given).
    params : A1Params
    """

    __name__ = "SynVA-A1"
    # the SHA-256 of the checkpoint file it was loaded from (None for a model trained in this process)
    checkpoint_sha256 = None

    def __init__(self, *, model, canonical_vertices, canonical_faces, rim, basis, stats, conditions, params):
        self.model, self.canonical_vertices, self.canonical_faces = model, canonical_vertices, canonical_faces
        self.rim, self.basis, self.stats, self.conditions, self.params = rim, basis, stats, conditions, params

    @property
    def needs_vessel(self) -> bool:
        """With the vessel branch, editing passes the opened vessel (``vessel=(vertices, faces, loop)``)."""
        return bool(self.params.vessel_branch)

    @torch.no_grad()
    def sample_frame(self, condition, rng, vessel_inputs=None) -> np.ndarray:
        """Vertices in the ostium frame for one condition vector.

        Parameters
        ----------
        condition : (c,) float
            Raw units (:func:`sac_condition`).
        rng : int or numpy.random.Generator
            Draws the latent code.
        vessel_inputs : dict, optional
            :func:`vessel_condition`'s dict, needed when the model has the vessel branch.

        Returns
        -------
        (n, 3) float
            The canonical sac's vertices, deformed.
        """
        st = self.stats
        c = torch.tensor(((np.asarray(condition) - st["cm"]) / st["cs"])[None], dtype=torch.float32)
        z = torch.tensor(as_generator(rng).standard_normal((1, self.model.latent)), dtype=torch.float32)
        extra = None
        if self.params.vessel_branch:
            if vessel_inputs is None:
                raise SynVAInputError("this A1 model conditions on the vessel: call it with vessel=(vertices, faces, loop)")
            extra = tuple(torch.tensor(vessel_inputs[k][None], dtype=torch.float32) for k in ("patch", "oparams", "ring"))
        x = self.model.decode(z, c, extra)[0].numpy() * st["xs"] + st["xm"]
        k = self.basis.shape[1]
        return decode(self.canonical_vertices, self.basis, x[: 3 * k].reshape(k, 3), np.exp(x[-1]))

    def __call__(self, ostium, rng, morphology=None, vessel=None):
        rng = as_generator(rng)
        if morphology is None:
            cond = self.conditions[int(rng.integers(len(self.conditions)))].copy()
        else:  # descriptors in the vessel's units -> ostium-radius units, as the training conditions
            missing = [k for k in CONDITION if k not in morphology]
            if missing:
                raise SynVAInputError(f"morphology lacks {missing}")
            cond = np.array([morphology[k] / ostium.contour_radius ** _DIM[k] for k in CONDITION] + [0.0], float)
        cond[-1] = np.log(ostium.contour_radius)
        R = rotation_to_z(ostium.normal)
        vin = None
        if self.params.vessel_branch:
            if vessel is None:
                raise SynVAInputError("this A1 model conditions on the vessel: call it through editing.add_aneurysm "
                                      "or with vessel=(vertices, faces, loop)")
            vv, _, loop = vessel
            to_frame = lambda x: ((np.asarray(x, float) - ostium.centroid) @ R.T) / ostium.contour_radius  # noqa: E731
            vin = vessel_condition(to_frame(np.asarray(vv)[np.asarray(loop)]), to_frame(vv), self.params)
        v = self.sample_frame(cond, rng, vin)
        # the frame's unit ring sits on the contour: scale by the contour radius
        return (v * ostium.contour_radius) @ R + ostium.centroid, self.canonical_faces.copy()

    def save(self, path):
        """Write the model to ``path`` atomically, as tensors, numbers, strings, lists and dicts only,
        so that ``torch.load(path, weights_only=True)`` reads it (no pickled objects, no code).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        from ..checkpoint import save_checkpoint

        return save_checkpoint(path, {"state_dict": self.model.state_dict(), "params": asdict(self.params),
                                      "canonical_vertices": self.canonical_vertices,
                                      "canonical_faces": self.canonical_faces, "rim": self.rim, "basis": self.basis,
                                      "stats": self.stats, "conditions": self.conditions,
                                      "dims": [self.model.dec[-1].out_features, int(self.stats["cm"].shape[0])]},
                               format="synva-a1-2")

    @classmethod
    def load(cls, path):
        """Read a model written by :meth:`save`; a file that needs anything beyond plain data is refused."""
        from ..checkpoint import load_checkpoint, to_arrays
        from ..io import file_sha256

        try:
            ck = load_checkpoint(path, format="synva-a1-2")
        except SynVAInputError as exc:
            try:
                ck = load_checkpoint(path, format="synva-a1-1")  # before the vessel branch: cond.0 -> cond.proj.0
            except SynVAInputError:
                raise exc from None
            ck["state_dict"] = {k.replace("cond.0.", "cond.proj.0.", 1): v for k, v in ck["state_dict"].items()}
        ck = {k: (v if k == "state_dict" else to_arrays(v)) for k, v in ck.items()}
        p = A1Params(**ck["params"])
        m = CondGHDVAE(ck["dims"][0], ck["dims"][1], latent=p.latent, hidden=p.hidden, cond_embed=p.cond_embed,
                       vessel=p.vessel_branch)
        m.load_state_dict(ck["state_dict"])
        m.eval()
        gen = cls(model=m, canonical_vertices=ck["canonical_vertices"], canonical_faces=ck["canonical_faces"],
                  rim=ck["rim"], basis=ck["basis"], stats=ck["stats"], conditions=ck["conditions"], params=p)
        gen.checkpoint_sha256 = file_sha256(path)  # a dataset records which model grew its sacs
        return gen


__all__ = ["A1Params", "CondGHDVAE", "VesselOstiumNet", "vessel_condition", "A1Generator", "sac_condition",
           "CONDITION"]
