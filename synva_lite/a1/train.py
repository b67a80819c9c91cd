"""SynVA-A1 fitting and training: aligned sacs, their GHD fits, and the conditional GHD-VAE's training.

:func:`prepare_cases` aligns the open sacs to the ostium frame, builds the canonical sac and its
graph-harmonic basis and fits GHD to each; :func:`train_a1` trains (or fine-tunes) the
:class:`~synva_lite.a1.model.CondGHDVAE` with the loss groups described in :mod:`synva_lite.a1.model`;
:func:`sacs_from_dataset` reads the sacs of a dataset folder.
"""

from __future__ import annotations

import time

import numpy as np

from .._optional import require
from ..errors import SynVAInputError
from .ghd import align_sac, canonical_sac, fit_ghd, laplacian_basis
from .model import A1Generator, A1Params, CondGHDVAE, sac_condition, vessel_condition
from ..torch_state import torch_state

torch = require("torch")
nn = torch.nn


def prepare_cases(sacs, params: A1Params | None = None, *, progress: bool = True, reference=None):
    """Align the open sacs, build the canonical sac and its basis, fit GHD to each.

    Parameters
    ----------
    sacs : list of tuples
        ``(vertices, faces, morphology dict)`` per case, or ``(vertices, faces, morphology,
        vessel_points)`` with the case's vessel surface points (same units) for
        ``params.vessel_branch``.
    params : A1Params, optional
    progress : bool
    reference : A1Generator, optional
        Fit on this model's canonical sac and basis instead of building new ones (the cases a
        pretrained model is fine-tuned on, ``train_a1(..., init=reference)``).

    Returns
    -------
    dict
        The arrays the VAE trains on (``X`` targets, ``C`` conditions, the canonical mesh and basis,
        fit errors; ``patch``, ``oparams``, ``ring`` with the vessel branch; ``attach`` and
        ``center`` for the geometric losses).
    """
    from tqdm.auto import tqdm

    p = A1Params() if params is None else params
    with torch_state(threads=p.threads):
        if len(sacs) < 2:
            raise SynVAInputError(f"sacs: A1 needs at least 2 training sacs, got {len(sacs)}")
        if p.vessel_branch and any(len(t) < 4 for t in sacs):
            raise SynVAInputError("sacs: vessel_branch needs (vertices, faces, morphology, vessel_points) per case")
        aligned = [align_sac(t[0], t[1]) for t in sacs]
        if reference is None:
            cv, cf, rim = canonical_sac(aligned, n_lat=p.n_lat, n_lon=p.n_lon)
            B = laplacian_basis(cv, cf, min(p.k, len(cv)))
        else:
            cv, cf, rim, B = (reference.canonical_vertices, reference.canonical_faces, reference.rim, reference.basis)
        fits = [fit_ghd(cv, B, rim, a, iterations=p.fit_iterations, seed=p.seed)
                for a in tqdm(aligned, desc="GHD fits", unit="sac", disable=not progress)]
        X = np.stack([np.concatenate([ft["coeffs"].ravel(), [np.log(ft["scale"])]]) for ft in fits])
        Cn = np.stack([sac_condition(a, t[2]) for a, t in zip(aligned, sacs)])
        out = {"canonical_vertices": cv, "canonical_faces": cf, "rim": rim, "basis": B, "X": X, "C": Cn,
               "fit_chamfer": np.array([ft["chamfer"] for ft in fits]), "fit_rim": np.array([ft["rim"] for ft in fits])}
        conds = []
        for a, t in zip(aligned, sacs):
            vf = ((np.asarray(t[3], float) - a.t) @ a.R.T) / a.s if len(t) > 3 else np.zeros((1, 3))
            conds.append(vessel_condition(a.vertices[a.ring], vf, p))
        for key in ("patch", "oparams", "ring", "attach"):
            out[key] = np.stack([c[key] for c in conds])
        inner = [np.setdiff1d(np.unique(a.faces), a.ring) for a in aligned]
        out["center"] = np.stack([a.vertices[i].mean(axis=0) for a, i in zip(aligned, inner)])
        return out


def train_a1(data: dict, params: A1Params | None = None, *, progress: bool = True, init=None):
    """Train the conditional GHD-VAE on prepared cases; returns an :class:`~synva_lite.a1.model.A1Generator` and the history.

    ``init`` (an :class:`~synva_lite.a1.model.A1Generator`) fine-tunes it: ``data`` must be prepared with
    ``prepare_cases(..., reference=init)``; its normalisation statistics are kept and training starts
    from its weights (pass a lower ``lr`` in ``params``, as the paper does for fine-tuning).

    Parameters
    ----------
    data : dict
        From :func:`prepare_cases`.
    params : A1Params, optional
    progress : bool
    init : A1Generator, optional

    Returns
    -------
    generator : A1Generator
    history : dict
        Per-epoch losses and ``seconds``.
    """
    from tqdm.auto import tqdm

    p = A1Params() if params is None else params
    with torch_state(threads=p.threads, seed=p.seed):
        X, C = data["X"], data["C"]
        if init is None:
            xm, xs = X.mean(0), np.maximum(X.std(0), 1e-3)
            cm, cs = C.mean(0), np.maximum(C.std(0), 1e-6)
        else:
            if not isinstance(init, A1Generator):
                raise SynVAInputError(f"init must be an A1Generator, got {type(init).__name__}")
            if (init.basis.shape != data["basis"].shape or not np.allclose(init.basis, data["basis"])
                    or not np.allclose(init.canonical_vertices, data["canonical_vertices"])):
                raise SynVAInputError("init: data must be fitted on init's canonical sac (prepare_cases(..., reference=init))")
            bad = [k for k in ("latent", "hidden", "cond_embed", "vessel_branch") if getattr(init.params, k) != getattr(p, k)]
            if bad:
                raise SynVAInputError(f"init differs from params in {bad}: fine-tuning needs the same architecture")
            xm, xs, cm, cs = (init.stats[k] for k in ("xm", "xs", "cm", "cs"))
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

        model = CondGHDVAE(Xn.shape[1], Cn.shape[1], latent=p.latent, hidden=p.hidden, cond_embed=p.cond_embed,
                           vessel=p.vessel_branch)
        if init is not None:
            model.load_state_dict(init.model.state_dict())
        extra = None
        if p.vessel_branch:
            extra = tuple(torch.tensor(data[k], dtype=torch.float32) for k in ("patch", "oparams", "ring"))
        rim_t = torch.tensor(np.asarray(data["rim"]), dtype=torch.long)
        inner_t = torch.tensor(np.setdiff1d(np.arange(len(data["canonical_vertices"])), data["rim"]), dtype=torch.long)
        attach = torch.tensor(data["attach"], dtype=torch.float32)
        center = torch.tensor(data["center"], dtype=torch.float32)
        opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=1e-4)
        Vt = vertices(Xn).detach()
        hist = {"loss": [], "recon": [], "kl": [], "prior": [], "geo": []}
        huber = nn.HuberLoss()
        t0 = time.perf_counter()
        for epoch in tqdm(range(p.epochs), desc="A1", unit="epoch", disable=not progress):
            model.train()
            mu, logvar = model.encode(Xn, Cn, extra)
            z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
            xr = model.decode(z, Cn, extra)
            Vr = vertices(xr)
            recon = ((xr[:, :-1] - Xn[:, :-1]) ** 2).mean() + huber(xr[:, -1], Xn[:, -1]) + 250 * ((Vr - Vt) ** 2).mean()
            kl_dim = 0.5 * (mu ** 2 + logvar.exp() - 1 - logvar).mean(0)
            kl = torch.clamp(kl_dim, min=0.02).sum()
            side = torch.relu(-Vr[:, :, 2].mean(1)).mean()
            geo = torch.zeros(())
            if p.geo_losses:  # the paper's interface terms on the decoded posterior sac (ostium frame)
                l_attach = torch.cdist(attach, Vr).amin(dim=2).mean()
                l_center = ((Vr[:, inner_t].mean(1) - center) ** 2).sum(1).mean()
                l_open = (Vr[:, rim_t].mean(1) ** 2).sum(1).mean()
                geo = 5.0 * l_attach + 10.0 * l_center + 10.0 * l_open
            xp = model.decode(torch.randn_like(mu), Cn, extra)
            prior = 0.25 * huber(xp, Xn) + 0.25 * ((xp.mean(0) - Xn.mean(0)) ** 2).mean() + \
                8.0 * ((xp.std(0) - Xn.std(0)) ** 2).mean()
            beta = 0.01 * min(1.0, (epoch + 1) / p.kl_warmup)
            loss = recon + beta * kl + 2.0 * side + prior + geo
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            for key, val in (("loss", loss), ("recon", recon), ("kl", kl), ("prior", prior), ("geo", geo)):
                hist[key].append(float(val.detach()))
        hist["seconds"] = time.perf_counter() - t0
        model.eval()
        gen = A1Generator(model=model, canonical_vertices=data["canonical_vertices"],
                          canonical_faces=data["canonical_faces"], rim=data["rim"], basis=data["basis"],
                          stats={"xm": xm, "xs": xs, "cm": cm, "cs": cs}, conditions=C, params=p)
        return gen, hist


def sacs_from_dataset(root, *, limit: int | None = None, vessel: bool = False, ids=None):
    """``[(vertices, faces, physical morphology), ...]`` of the aneurysm sub-meshes of a dataset folder
    (physical units); with ``vessel`` each tuple also holds the vessel part's vertices (for
    ``A1Params.vessel_branch``). ``ids`` restricts to those sample ids (a split).

    Parameters
    ----------
    root : str or Path
        A dataset folder.
    limit : int, optional
        At most this many samples.
    vessel : bool
    ids : iterable of str, optional

    Returns
    -------
    list of tuple
    """
    from pathlib import Path

    from ..dataset import read_index
    from ..sample import load_sample

    root = Path(root)
    df = read_index(root)
    ok = df[(df.status == "ok") & ~df.healthy]["id"].tolist()
    if ids is not None:
        keep = set(ids)
        ok = [i for i in ok if i in keep]
    out = []
    for sid in ok[:limit]:
        s = load_sample(root / "samples" / sid)
        v, f, _, _ = s.submesh("aneurysm")
        t = (s.to_physical(v), f, s.morphology["physical"])
        if vessel:
            t = t + (s.to_physical(s.submesh("vessel")[0]),)
        out.append(t)
    return out


__all__ = ["prepare_cases", "train_a1", "sacs_from_dataset"]
