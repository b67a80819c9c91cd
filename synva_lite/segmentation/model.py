"""A compact EdgeConv network (DGCNN, Wang et al. 2019) for 0/1/2 vertex labels.

The paper trains Point Transformer V3 on GPUs (``synva export pointcept``); this model is the
small-scale stand-in that trains on 2 CPU cores in minutes. EdgeConv builds, for each point, the
features ``(x_j - x_i, x_i)`` of its ``k`` nearest neighbours, applies a shared MLP and takes the
maximum: local geometry (curvature, the neck's saddle) is what tells the ostium from the wall.
"""

from __future__ import annotations

from .._optional import require

torch = require("torch")
nn = torch.nn


def knn(x, k: int):
    """The k nearest neighbours of each point (self included), by a dense distance matrix.

    Parameters
    ----------
    x : torch.Tensor, shape (B, C, N)
        Points or features.
    k : int

    Returns
    -------
    torch.Tensor, shape (B, N, k), int64
    """
    inner = -2 * torch.matmul(x.transpose(2, 1), x)
    sq = (x ** 2).sum(dim=1, keepdim=True)
    dist = -sq - inner - sq.transpose(2, 1)
    return dist.topk(k=k, dim=-1)[1]


def edge_features(x, idx):
    """EdgeConv's edge features: neighbour minus centre, and the centre.

    Parameters
    ----------
    x : torch.Tensor, shape (B, C, N)
    idx : torch.Tensor, shape (B, N, k)
        Neighbour indices (:func:`knn`).

    Returns
    -------
    torch.Tensor, shape (B, 2C, N, k)
    """
    B, C, N = x.shape
    k = idx.shape[-1]
    base = torch.arange(B, device=x.device).view(-1, 1, 1) * N
    flat = (idx + base).view(-1)
    xt = x.transpose(2, 1).contiguous()
    nb = xt.view(B * N, C)[flat].view(B, N, k, C)
    centre = xt.view(B, N, 1, C).expand(-1, -1, k, -1)
    return torch.cat([nb - centre, centre], dim=3).permute(0, 3, 1, 2).contiguous()


class EdgeConv(nn.Module):
    """One EdgeConv layer: an MLP over (x_i, x_j - x_i) for the k nearest neighbours j, max-pooled.

    Parameters
    ----------
    c_in, c_out : int
        Input and output channels.
    """
    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.mlp = nn.Sequential(nn.Conv2d(2 * c_in, c_out, 1, bias=False), nn.BatchNorm2d(c_out), nn.LeakyReLU(0.2))

    def forward(self, x, idx):
        """Edge features max-pooled over the neighbours.

        Parameters
        ----------
        x : (B, C, N) tensor
        idx : (B, N, k) long tensor
            Neighbour ids.

        Returns
        -------
        (B, C_out, N) tensor
        """
        return self.mlp(edge_features(x, idx)).max(dim=-1)[0]


class SegNet(nn.Module):
    """EdgeConv x3 (neighbours from xyz, then from features), a global feature, a per-point head.

    Input ``(B, 6, N)``: xyz and normals. Output ``(B, n_classes, N)`` logits.

    Parameters
    ----------
    k : int
        Neighbours per EdgeConv layer.
    width : int
        Base channel width (the layers have w, w, 2w channels; 90k parameters at 32).
    n_classes, in_channels : int
    """

    def __init__(self, *, k: int = 16, width: int = 32, n_classes: int = 3, in_channels: int = 6):
        super().__init__()
        self.k = int(k)
        w = int(width)
        self.e1 = EdgeConv(in_channels, w)
        self.e2 = EdgeConv(w, w)
        self.e3 = EdgeConv(w, 2 * w)
        self.glob = nn.Sequential(nn.Conv1d(4 * w, 8 * w, 1, bias=False), nn.BatchNorm1d(8 * w), nn.LeakyReLU(0.2))
        self.head = nn.Sequential(nn.Conv1d(12 * w, 4 * w, 1, bias=False), nn.BatchNorm1d(4 * w), nn.LeakyReLU(0.2),
                                  nn.Conv1d(4 * w, n_classes, 1))

    def forward(self, x):
        """Class logits of every point.

        Parameters
        ----------
        x : (B, 6, N) tensor
            Coordinates and normals.

        Returns
        -------
        (B, 3, N) tensor
        """
        N = x.shape[-1]
        idx = knn(x[:, :3], self.k)
        f1 = self.e1(x, idx)
        f2 = self.e2(f1, knn(f1, self.k))
        f3 = self.e3(f2, knn(f2, self.k))
        local = torch.cat([f1, f2, f3], dim=1)
        g = self.glob(local).max(dim=-1, keepdim=True)[0].expand(-1, -1, N)
        return self.head(torch.cat([local, g], dim=1))


__all__ = ["SegNet", "EdgeConv", "knn", "edge_features"]
