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
- the vessel-patch branch and the attachment, sac-centre and opening-centre losses are left out.

:class:`A1Generator` plugs into :func:`synva_lite.editing.add_aneurysm` as ``generator=``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from .._optional import require
from ..errors import SynVAInputError, check_int
from .ghd import align_sac, canonical_sac, decode, fit_ghd, laplacian_basis, rotation_to_z

torch = require("torch")
nn = torch.nn

CONDITION = ("A_A", "V_A", "A_CH", "V_CH", "D_max", "H_max", "W_max", "H_ortho", "W_ortho")
_DIM = {"A_A": 2, "V_A": 3, "A_CH": 2, "V_CH": 3, "D_max": 1, "H_max": 1, "W_max": 1, "H_ortho": 1, "W_ortho": 1}



@dataclass(frozen=True)
class A1Params:
    """Settings of :func:`prepare_cases` and :func:`train_a1`.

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
    seed: int = 0
    threads: int = 2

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


class CondGHDVAE(nn.Module):
    """Encoder and decoder: a linear input projection and one residual MLP block each."""

    def __init__(self, x_dim: int, c_dim: int, *, latent: int = 16, hidden: int = 256, cond_embed: int = 64):
        super().__init__()
        self.cond = nn.Sequential(nn.Linear(c_dim, cond_embed), nn.SiLU())
        self.enc = nn.Sequential(nn.Linear(x_dim + cond_embed, hidden), nn.SiLU(), _Res(hidden), nn.SiLU(),
                                 nn.Linear(hidden, 2 * latent))
        self.dec = nn.Sequential(nn.Linear(latent + cond_embed, hidden), nn.SiLU(), _Res(hidden), nn.SiLU(),
                                 nn.Linear(hidden, x_dim))
        self.latent = latent

    def encode(self, x, c):
        mu, logvar = self.enc(torch.cat([x, self.cond(c)], 1)).chunk(2, dim=1)
        return mu, logvar.clamp(-10, 10)

    def decode(self, z, c):
        return self.dec(torch.cat([z, self.cond(c)], 1))


def sac_condition(aligned, morphology_physical) -> np.ndarray:
    """The condition vector of one case: nine descriptors in ostium-radius units and log radius."""
    s = aligned.s
    return np.array([morphology_physical[k] / s ** _DIM[k] for k in CONDITION] + [np.log(s)], dtype=np.float64)


def prepare_cases(sacs, params: A1Params | None = None, *, progress: bool = True):
    """Align the open sacs ``[(vertices, faces, morphology dict), ...]``, build the canonical sac and
    its basis, fit GHD to each. Returns a dict with the arrays the VAE trains on."""
    from tqdm.auto import tqdm

    p = A1Params() if params is None else params
    torch.set_num_threads(p.threads)
    if len(sacs) < 2:
        raise SynVAInputError(f"sacs: A1 needs at least 2 training sacs, got {len(sacs)}")
    aligned = [align_sac(v, f) for v, f, _ in sacs]
    cv, cf, rim = canonical_sac(aligned, n_lat=p.n_lat, n_lon=p.n_lon)
    k = min(p.k, len(cv))
    B = laplacian_basis(cv, cf, k)
    fits = [fit_ghd(cv, B, rim, a, iterations=p.fit_iterations, seed=p.seed)
            for a in tqdm(aligned, desc="GHD fits", unit="sac", disable=not progress)]
    X = np.stack([np.concatenate([ft["coeffs"].ravel(), [np.log(ft["scale"])]]) for ft in fits])
    Cn = np.stack([sac_condition(a, m) for a, (_, _, m) in zip(aligned, sacs)])
    return {"canonical_vertices": cv, "canonical_faces": cf, "rim": rim, "basis": B, "X": X, "C": Cn,
            "fit_chamfer": np.array([ft["chamfer"] for ft in fits]), "fit_rim": np.array([ft["rim"] for ft in fits])}


def train_a1(data: dict, params: A1Params | None = None, *, progress: bool = True):
    """Train the conditional GHD-VAE on prepared cases; returns an :class:`A1Generator` and the history."""
    from tqdm.auto import tqdm

    p = A1Params() if params is None else params
    torch.set_num_threads(p.threads)
    torch.manual_seed(p.seed)
    X, C = data["X"], data["C"]
    xm, xs = X.mean(0), np.maximum(X.std(0), 1e-3)
    cm, cs = C.mean(0), np.maximum(C.std(0), 1e-6)
    Xn = torch.tensor((X - xm) / xs, dtype=torch.float32)
    Cn = torch.tensor((C - cm) / cs, dtype=torch.float32)
    k = data["basis"].shape[1]
    V0 = torch.tensor(data["canonical_vertices"], dtype=torch.float32)
    Phi = torch.tensor(data["basis"], dtype=torch.float32)
    xm_t, xs_t = torch.tensor(xm, dtype=torch.float32), torch.tensor(xs, dtype=torch.float32)

    def vertices(xn):  # standardised GHD vectors -> frame vertices (B, n, 3)
        x = xn * xs_t + xm_t
        coeffs = x[:, : 3 * k].view(-1, k, 3)
        return torch.exp(x[:, -1:]).unsqueeze(-1) * (V0 + torch.einsum("nk,bkc->bnc", Phi, coeffs))

    model = CondGHDVAE(Xn.shape[1], Cn.shape[1], latent=p.latent, hidden=p.hidden, cond_embed=p.cond_embed)
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=1e-4)
    Vt = vertices(Xn).detach()
    hist = {"loss": [], "recon": [], "kl": [], "prior": []}
    huber = nn.HuberLoss()
    t0 = time.perf_counter()
    for epoch in tqdm(range(p.epochs), desc="A1", unit="epoch", disable=not progress):
        model.train()
        mu, logvar = model.encode(Xn, Cn)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        xr = model.decode(z, Cn)
        Vr = vertices(xr)
        recon = ((xr[:, :-1] - Xn[:, :-1]) ** 2).mean() + huber(xr[:, -1], Xn[:, -1]) + 250 * ((Vr - Vt) ** 2).mean()
        kl_dim = 0.5 * (mu ** 2 + logvar.exp() - 1 - logvar).mean(0)
        kl = torch.clamp(kl_dim, min=0.02).sum()
        side = torch.relu(-Vr[:, :, 2].mean(1)).mean()
        xp = model.decode(torch.randn_like(mu), Cn)
        prior = 0.25 * huber(xp, Xn) + 0.25 * ((xp.mean(0) - Xn.mean(0)) ** 2).mean() + \
            8.0 * ((xp.std(0) - Xn.std(0)) ** 2).mean()
        beta = 0.01 * min(1.0, (epoch + 1) / p.kl_warmup)
        loss = recon + beta * kl + 2.0 * side + prior
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        for key, val in (("loss", loss), ("recon", recon), ("kl", kl), ("prior", prior)):
            hist[key].append(float(val.detach()))
    hist["seconds"] = time.perf_counter() - t0
    model.eval()
    gen = A1Generator(model=model, canonical_vertices=data["canonical_vertices"],
                      canonical_faces=data["canonical_faces"], rim=data["rim"], basis=data["basis"],
                      stats={"xm": xm, "xs": xs, "cm": cm, "cs": cs}, conditions=C, params=p)
    return gen, hist


class A1Generator:
    """Samples open aneurysm sacs for an ostium (the ``generator`` interface of editing).

    ``gen(ostium, rng)`` returns ``(vertices, faces)`` in the vessel's coordinates: a latent code
    from the standard normal prior is decoded under the condition (a training case's shape
    descriptors, drawn with ``rng``, unless ``morphology`` is given, and the ostium's contour
    radius), and the sac is placed with its rim on the contour.
    """

    def __init__(self, *, model, canonical_vertices, canonical_faces, rim, basis, stats, conditions, params):
        self.model, self.canonical_vertices, self.canonical_faces = model, canonical_vertices, canonical_faces
        self.rim, self.basis, self.stats, self.conditions, self.params = rim, basis, stats, conditions, params

    @torch.no_grad()
    def sample_frame(self, condition, rng) -> np.ndarray:
        """Vertices in the ostium frame for one condition vector (raw units)."""
        st = self.stats
        c = torch.tensor(((np.asarray(condition) - st["cm"]) / st["cs"])[None], dtype=torch.float32)
        z = torch.tensor(np.random.default_rng(rng).standard_normal((1, self.model.latent)), dtype=torch.float32)
        x = self.model.decode(z, c)[0].numpy() * st["xs"] + st["xm"]
        k = self.basis.shape[1]
        return decode(self.canonical_vertices, self.basis, x[: 3 * k].reshape(k, 3), np.exp(x[-1]))

    def __call__(self, ostium, rng, morphology=None):
        rng = np.random.default_rng(rng)
        if morphology is None:
            cond = self.conditions[int(rng.integers(len(self.conditions)))].copy()
        else:
            cond = np.array([morphology[k] for k in CONDITION] + [0.0], float)
        cond[-1] = np.log(ostium.radius)
        v = self.sample_frame(cond, rng)
        R = rotation_to_z(ostium.normal)
        # the frame's unit ring sits on the contour: scale by the contour radius
        return (v * ostium.radius) @ R + ostium.centroid, self.canonical_faces.copy()

    def save(self, path):
        """Write the model to ``path`` atomically, as tensors, numbers, strings, lists and dicts only,
        so that ``torch.load(path, weights_only=True)`` reads it (no pickled objects, no code)."""
        from ..checkpoint import save_checkpoint

        return save_checkpoint(path, {"state_dict": self.model.state_dict(), "params": asdict(self.params),
                                      "canonical_vertices": self.canonical_vertices,
                                      "canonical_faces": self.canonical_faces, "rim": self.rim, "basis": self.basis,
                                      "stats": self.stats, "conditions": self.conditions,
                                      "dims": [self.model.dec[-1].out_features, self.model.cond[0].in_features]},
                               format="synva-a1-1")

    @classmethod
    def load(cls, path):
        """Read a model written by :meth:`save`; a file that needs anything beyond plain data is refused."""
        from ..checkpoint import load_checkpoint, to_arrays

        ck = load_checkpoint(path, format="synva-a1-1")
        ck = {k: (v if k == "state_dict" else to_arrays(v)) for k, v in ck.items()}
        p = A1Params(**ck["params"])
        m = CondGHDVAE(ck["dims"][0], ck["dims"][1], latent=p.latent, hidden=p.hidden, cond_embed=p.cond_embed)
        m.load_state_dict(ck["state_dict"])
        m.eval()
        return cls(model=m, canonical_vertices=ck["canonical_vertices"], canonical_faces=ck["canonical_faces"],
                   rim=ck["rim"], basis=ck["basis"], stats=ck["stats"], conditions=ck["conditions"], params=p)


def sacs_from_dataset(root, *, limit: int | None = None):
    """``[(vertices, faces, physical morphology), ...]`` of the aneurysm sub-meshes of a dataset folder."""
    from pathlib import Path

    from ..dataset import read_index
    from ..sample import load_sample

    root = Path(root)
    df = read_index(root)
    ids = df[(df.status == "ok") & ~df.healthy]["id"].tolist()[:limit]
    out = []
    for sid in ids:
        s = load_sample(root / "samples" / sid)
        v, f, _, _ = s.submesh("aneurysm")
        out.append((s.to_physical(v), f, s.morphology["physical"]))
    return out


__all__ = ["A1Params", "CondGHDVAE", "A1Generator", "prepare_cases", "train_a1", "sac_condition", "sacs_from_dataset",
           "CONDITION"]
