"""SynVA-A2's condition encoder: a vessel point cloud with normals becomes the transformer's first tokens.

The paper's frozen Michelangelo ShapeVAE (257 tokens) cannot be downloaded here; this small trainable
encoder stands in for it (:class:`PointEncoder`: farthest-point centres, k-nearest-neighbour groups, a
shared MLP with max pooling, one global token).
"""

from __future__ import annotations

import numpy as np

from .._optional import require

torch = require("torch")
nn = torch.nn


def groups(points, m: int, k: int) -> tuple:
    """Centres (farthest-point sampling) and the ``k`` nearest points of each.

    Distances do not change under the augmentation's z-rotation, so a case's groups are computed once.

    Parameters
    ----------
    points : (n, 3) float
    m, k : int
        Groups and members per group.

    Returns
    -------
    centres : (m,) int64
    members : (m, k) int64
        Indices into ``points``.
    """
    from scipy.spatial import cKDTree

    from ..geometry.sampling import farthest_points

    c = farthest_points(points, m)
    _, nn_ = cKDTree(points).query(np.asarray(points)[c], k=min(k, len(points)))
    return c, np.asarray(nn_, np.int64).reshape(len(c), -1)


class PointEncoder(nn.Module):
    """Point cloud with normals -> ``1 + m`` condition tokens (one global, one per group).

    Parameters
    ----------
    hidden : int
        The decoder's width (the tokens' size).
    width : int
        The per-group feature width.
    """

    def __init__(self, hidden: int, width: int = 128):
        super().__init__()
        self.local = nn.Sequential(nn.Linear(6, 64), nn.GELU(), nn.Linear(64, width), nn.GELU(), nn.Linear(width, width))
        self.token = nn.Sequential(nn.Linear(width + 3, hidden), nn.GELU(), nn.Linear(hidden, hidden))
        self.glob = nn.Linear(width, hidden)

    def forward(self, cloud, centres, members):
        """The condition tokens of a batch of clouds.

        Parameters
        ----------
        cloud : (B, N, 6) tensor
            Points and normals.
        centres : (B, m) long tensor
        members : (B, m, k) long tensor
            From :func:`groups`.

        Returns
        -------
        (B, 1 + m, hidden) tensor
        """
        b = torch.arange(cloud.shape[0], device=cloud.device)[:, None, None]
        g = cloud[b, members]  # B, m, k, 6
        c = cloud[b[:, :, 0], centres]  # B, m, 6
        rel = torch.cat([(g[..., :3] - c[:, :, None, :3]) * 8.0, g[..., 3:]], -1)
        f = self.local(rel).amax(dim=2)  # B, m, width
        tok = self.token(torch.cat([f, c[..., :3]], -1))
        return torch.cat([self.glob(f.amax(dim=1))[:, None], tok], 1)


__all__ = ["PointEncoder", "groups"]
