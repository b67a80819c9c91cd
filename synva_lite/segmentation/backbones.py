"""Stronger point-cloud backbones than :class:`~.model.SegNet`, in plain torch (no compiled extras).

- :class:`DGCNN` -- the part-segmentation network of Wang et al. (2019): three EdgeConv blocks
  (two-layer edge MLPs in the first two), a 1-D convolution to a global embedding, its maximum
  broadcast to every point, and a three-layer head with dropout.
- :class:`PointNet2` -- PointNet++ (Qi et al. 2017) single-scale grouping: set abstraction levels
  (farthest point sampling, grouping, a shared MLP on the relative coordinates and the features,
  max-pooling), then feature propagation back to every point by inverse-distance interpolation of
  the three nearest centres, with skip connections.

torch-geometric 2.8 has both kinds of layer, but its ``fps``, ``knn`` and ``radius`` need
torch-cluster, which does not install on CPU from the registry; the few lines of farthest point
sampling and k-nearest grouping below are the dense, batched equivalent (tested against a brute
force). PointNet++ groups by the ``k`` nearest points of each centre instead of a ball of fixed
radius (the variant PointNeXt and Point Transformer use): the real clouds' density varies by a
factor of ten, and a fixed ball would hold a handful of points on sparse ones.

Both take ``(B, 6, N)`` (coordinates and normals) and return ``(B, n_classes, N)`` logits, like
:class:`~.model.SegNet`; :func:`build_model` picks one by name.
"""

from __future__ import annotations

from .._optional import require
from ..errors import SynVAInputError
from .model import EdgeConv, SegNet, edge_features, knn

torch = require("torch")
nn = torch.nn

#: the names :func:`build_model` accepts, with the ``(k, width)`` each was measured with (the
#: segmentation guide's comparison; the classes' defaults)
BACKBONES = {"pointnet2": (32, 64), "dgcnn": (20, 64), "edgeconv": (16, 32)}


def _mlp(sizes, dim: int = 1):
    """Shared 1 x 1 convolutions (no bias), batch norm and LeakyReLU(0.2) over ``sizes``, on
    (B, C, N) tensors (``dim=1``) or (B, C, M, K) ones (``dim=2``)."""
    conv, norm = (nn.Conv1d, nn.BatchNorm1d) if dim == 1 else (nn.Conv2d, nn.BatchNorm2d)
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [conv(a, b, 1, bias=False), norm(b), nn.LeakyReLU(0.2)]
    return nn.Sequential(*layers)


class _EdgeBlock(nn.Module):
    """EdgeConv with a multi-layer edge MLP (DGCNN's first two blocks)."""

    def __init__(self, sizes):
        super().__init__()
        self.mlp = _mlp([2 * sizes[0], *sizes[1:]], dim=2)

    def forward(self, x, idx):
        return self.mlp(edge_features(x, idx)).max(dim=-1)[0]


class DGCNN(nn.Module):
    """DGCNN for part segmentation (Wang et al. 2019, without the shape-category input).

    Blocks of width ``w`` (64 in the paper): EdgeConv(6 -> w -> w) on the coordinates' k nearest
    neighbours, EdgeConv(w -> w -> w) and EdgeConv(w -> w) on the features' (the dynamic graph),
    a convolution of the three blocks' 3w channels to ``16 w`` (1024), its global maximum
    concatenated to every point, and a head 256 -> 256 -> 128 -> classes (scaled by ``w / 64``)
    with dropout 0.5 before the last two layers.

    Parameters
    ----------
    k : int
        Neighbours per EdgeConv (the paper: 20).
    width : int
        Block width ``w``.
    n_classes, in_channels : int
    dropout : float
    """

    def __init__(self, *, k: int = 20, width: int = 64, n_classes: int = 3, in_channels: int = 6,
                 dropout: float = 0.5):
        super().__init__()
        self.k = int(k)
        w = int(width)
        self.e1 = _EdgeBlock([in_channels, w, w])
        self.e2 = _EdgeBlock([w, w, w])
        self.e3 = EdgeConv(w, w)
        self.glob = _mlp([3 * w, 16 * w])
        h = 4 * w
        self.head = nn.Sequential(_mlp([19 * w, h, h]), nn.Dropout(dropout), _mlp([h, 2 * w]),
                                  nn.Dropout(dropout), nn.Conv1d(2 * w, n_classes, 1))

    def forward(self, x):
        """Class logits of every point.

        Parameters
        ----------
        x : (B, 6, N) tensor

        Returns
        -------
        (B, n_classes, N) tensor
        """
        N = x.shape[-1]
        f1 = self.e1(x, knn(x[:, :3], self.k))
        f2 = self.e2(f1, knn(f1, self.k))
        f3 = self.e3(f2, knn(f2, self.k))
        local = torch.cat([f1, f2, f3], dim=1)
        g = self.glob(local).max(dim=-1, keepdim=True)[0].expand(-1, -1, N)
        return self.head(torch.cat([local, g], dim=1))


def farthest_point_sample(xyz, m: int):
    """Indices of ``m`` farthest-point-sampled points of each cloud, starting at point 0.

    Parameters
    ----------
    xyz : torch.Tensor, shape (B, N, 3)
    m : int
        Points to keep (at most N).

    Returns
    -------
    torch.Tensor, shape (B, m), int64
        Each row's points in the order they were chosen (deterministic: ties go to the lowest index).
    """
    B, N, _ = xyz.shape
    m = min(int(m), N)
    out = torch.zeros(B, m, dtype=torch.long, device=xyz.device)
    dist = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    cur = torch.zeros(B, dtype=torch.long, device=xyz.device)
    rows = torch.arange(B, device=xyz.device)
    for i in range(m):
        out[:, i] = cur
        d = ((xyz - xyz[rows, cur][:, None, :]) ** 2).sum(-1)
        dist = torch.minimum(dist, d)
        cur = dist.argmax(-1)
    return out


def gather(x, idx):
    """``x[b, idx[b, ...]]`` for every batch row.

    Parameters
    ----------
    x : torch.Tensor, shape (B, N, C)
    idx : torch.Tensor, shape (B, ...), int64

    Returns
    -------
    torch.Tensor, shape (B, ..., C)
    """
    B = x.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


def knn_query(query, ref, k: int):
    """The ``k`` nearest points of ``ref`` to each point of ``query`` (squared distances and indices).

    Parameters
    ----------
    query : torch.Tensor, shape (B, M, 3)
    ref : torch.Tensor, shape (B, N, 3)
    k : int
        At most N.

    Returns
    -------
    (torch.Tensor, torch.Tensor)
        Distances (B, M, k), nearest first, and indices (B, M, k) into ``ref``.
    """
    d = torch.cdist(query, ref).square()
    k = min(int(k), ref.shape[1])
    dist, idx = d.topk(k, dim=-1, largest=False)
    return dist, idx


class SetAbstraction(nn.Module):
    """One PointNet++ level: ``m`` centres by farthest point sampling, their ``k`` nearest points,
    a shared MLP over (relative coordinates / scale, features), max-pooled.

    Parameters
    ----------
    ratio : float
        Centres per input point.
    k : int
        Points grouped per centre.
    sizes : list of int
        The MLP's channels, the first being the input features' (3 are added for the coordinates).
    """

    def __init__(self, ratio: float, k: int, sizes):
        super().__init__()
        self.ratio, self.k = float(ratio), int(k)
        self.mlp = _mlp([sizes[0] + 3, *sizes[1:]], dim=2)

    def forward(self, xyz, feat):
        """Centres and their features.

        Parameters
        ----------
        xyz : (B, N, 3) tensor
        feat : (B, N, C) tensor

        Returns
        -------
        (torch.Tensor, torch.Tensor)
            Centres (B, m, 3) and features (B, m, C_out).
        """
        m = max(1, int(round(xyz.shape[1] * self.ratio)))
        centres = gather(xyz, farthest_point_sample(xyz, m))
        dist, idx = knn_query(centres, xyz, self.k)
        rel = gather(xyz, idx) - centres[:, :, None, :]
        scale = dist[..., -1:].clamp_min(1e-12).sqrt()[..., None]  # the group's radius
        grouped = torch.cat([rel / scale, gather(feat, idx)], dim=-1)  # (B, m, k, 3 + C)
        out = self.mlp(grouped.permute(0, 3, 1, 2)).max(dim=-1)[0]
        return centres, out.transpose(1, 2)


class FeaturePropagation(nn.Module):
    """PointNet++'s upsampling: features of the three nearest coarse points, weighted by inverse
    distance, concatenated with the finer level's own (the skip) and passed through an MLP.

    Parameters
    ----------
    sizes : list of int
        The MLP's channels, the first being the coarse plus the skip features'.
    """

    def __init__(self, sizes):
        super().__init__()
        self.mlp = _mlp(sizes)

    @staticmethod
    def interpolate(xyz_fine, xyz_coarse, feat_coarse):
        """The coarse features at the fine points: inverse-distance weights of the three nearest.

        Parameters
        ----------
        xyz_fine : (B, N, 3) tensor
        xyz_coarse : (B, M, 3) tensor
        feat_coarse : (B, M, C) tensor

        Returns
        -------
        (B, N, C) tensor
        """
        dist, idx = knn_query(xyz_fine, xyz_coarse, 3)
        w = 1.0 / (dist + 1e-8)
        w = w / w.sum(-1, keepdim=True)
        return (gather(feat_coarse, idx) * w[..., None]).sum(2)

    def forward(self, xyz_fine, xyz_coarse, feat_fine, feat_coarse):
        """Features of every fine point.

        Parameters
        ----------
        xyz_fine : (B, N, 3) tensor
        xyz_coarse : (B, M, 3) tensor
        feat_fine : (B, N, C1) tensor or None
        feat_coarse : (B, M, C2) tensor

        Returns
        -------
        (B, N, C_out) tensor
        """
        up = self.interpolate(xyz_fine, xyz_coarse, feat_coarse)
        f = up if feat_fine is None else torch.cat([up, feat_fine], dim=-1)
        return self.mlp(f.transpose(1, 2)).transpose(1, 2)


class PointNet2(nn.Module):
    """PointNet++ segmentation network (single-scale grouping, k-nearest groups).

    Four set-abstraction levels keep 1/4, 1/16, 1/64 and 1/256 of the points (2,048 -> 512 -> 128
    -> 32 -> 8) with ``k`` neighbours each and widths ``w, 2w, 4w, 8w`` (w = 64: 64 ... 512, the
    paper's ScanNet network at half its width), four feature-propagation levels back to every
    point with skip connections, and a head with dropout 0.5.

    Parameters
    ----------
    k : int
        Points grouped per centre.
    width : int
        ``w``.
    n_classes, in_channels : int
    dropout : float
    """

    def __init__(self, *, k: int = 32, width: int = 64, n_classes: int = 3, in_channels: int = 6,
                 dropout: float = 0.5):
        super().__init__()
        self.k = int(k)
        w = int(width)
        c0 = in_channels
        self.sa = nn.ModuleList([SetAbstraction(0.25, k, [c0, w // 2, w // 2, w]),
                                 SetAbstraction(0.25, k, [w, w, w, 2 * w]),
                                 SetAbstraction(0.25, k, [2 * w, 2 * w, 2 * w, 4 * w]),
                                 SetAbstraction(0.25, min(k, 16), [4 * w, 4 * w, 4 * w, 8 * w])])
        self.fp = nn.ModuleList([FeaturePropagation([8 * w + 4 * w, 4 * w, 4 * w]),
                                 FeaturePropagation([4 * w + 2 * w, 4 * w, 2 * w]),
                                 FeaturePropagation([2 * w + w, 2 * w, 2 * w]),
                                 FeaturePropagation([2 * w + c0, 2 * w, 2 * w, 2 * w])])
        self.head = nn.Sequential(_mlp([2 * w, 2 * w]), nn.Dropout(dropout), nn.Conv1d(2 * w, n_classes, 1))

    def forward(self, x):
        """Class logits of every point.

        Parameters
        ----------
        x : (B, 6, N) tensor

        Returns
        -------
        (B, n_classes, N) tensor
        """
        xyz = x[:, :3].transpose(1, 2).contiguous()
        feat = x.transpose(1, 2).contiguous()
        levels = [(xyz, feat)]
        for sa in self.sa:
            levels.append(sa(*levels[-1]))
        up = levels[-1][1]
        for i, fp in enumerate(self.fp):
            fine, coarse = levels[-2 - i], levels[-1 - i]
            up = fp(fine[0], coarse[0], fine[1], up)
        return self.head(up.transpose(1, 2))


def build_model(backbone: str = "edgeconv", *, k: int = 16, width: int = 32, n_classes: int = 3):
    """The segmentation network named ``backbone``.

    Parameters
    ----------
    backbone : {"edgeconv", "dgcnn", "pointnet2"}
        :class:`~.model.SegNet` (the compact EdgeConv), :class:`DGCNN` or :class:`PointNet2`.
    k, width : int
        Neighbours and base width (see each class).
    n_classes : int

    Returns
    -------
    torch.nn.Module
    """
    if backbone == "edgeconv":
        return SegNet(k=k, width=width, n_classes=n_classes)
    if backbone == "dgcnn":
        return DGCNN(k=k, width=width, n_classes=n_classes)
    if backbone == "pointnet2":
        return PointNet2(k=k, width=width, n_classes=n_classes)
    raise SynVAInputError(f"backbone must be one of {sorted(BACKBONES)}, got {backbone!r}")


__all__ = ["DGCNN", "PointNet2", "SetAbstraction", "FeaturePropagation", "farthest_point_sample", "knn_query",
           "gather", "build_model", "BACKBONES"]
