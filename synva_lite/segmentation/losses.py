"""The paper's segmentation loss: cross entropy plus Lovász-softmax, equal weights, ignore index -1.

Lovász-softmax (Berman, Rannen Triki and Blaschko, CVPR 2018) is the convex Lovász extension of
the Jaccard loss ``1 - IoU`` evaluated at the per-point errors ``m_i = |[y_i = c] - p_ic|``; sorting
the errors in decreasing order makes it a dot product with the discrete gradient of the Jaccard
loss along that order. Pointcept uses segmentation-models-pytorch's ``LovaszLoss`` in
``mode="multiclass"`` with ``per_image=False`` (the whole batch is one set) and the classes
present in the batch. It is hand-written here (a few lines) rather than imported, because
segmentation-models-pytorch pulls timm and torchvision; ``tests/test_segmentation.py`` checks it
against the Lovász extension computed from its definition (an integral over thresholds of the set
function) and against the exact Jaccard loss at 0/1 predictions.
"""

from __future__ import annotations

from .._optional import require
from .metrics import IGNORE_INDEX

torch = require("torch")


def lovasz_grad(gt_sorted):
    """Discrete gradient of the Jaccard loss along a sorted order.

    Parameters
    ----------
    gt_sorted : torch.Tensor, shape (P,)
        0/1 ground truth of one class, in the order of decreasing error.

    Returns
    -------
    torch.Tensor, shape (P,)
        ``J(1..i) - J(1..i-1)``: the weights of the sorted errors.
    """
    gts = gt_sorted.sum()
    intersection = gts - gt_sorted.cumsum(0)
    union = gts + (1.0 - gt_sorted).cumsum(0)
    jaccard = 1.0 - intersection / union
    if len(gt_sorted) > 1:
        jaccard[1:] = jaccard[1:] - jaccard[:-1]
    return jaccard


def lovasz_softmax(probs, labels, *, ignore_index: int = IGNORE_INDEX, classes: str = "present"):
    """Lovász-softmax over all points of a batch.

    Parameters
    ----------
    probs : torch.Tensor, shape (P, C)
        Class probabilities (softmax outputs) of P points.
    labels : torch.Tensor of int, shape (P,)
        True classes; points labeled ``ignore_index`` are left out.
    ignore_index : int
    classes : {"present", "all"}
        Average over the classes present in ``labels`` (Pointcept's setting) or over all C.

    Returns
    -------
    torch.Tensor
        A scalar; 0 when no point is left.
    """
    if classes not in ("present", "all"):
        raise ValueError(f"classes must be 'present' or 'all', got {classes!r}")
    keep = labels != ignore_index
    probs, labels = probs[keep], labels[keep]
    if probs.numel() == 0:
        return probs.sum() * 0.0
    losses = []
    for c in range(probs.shape[1]):
        fg = (labels == c).to(probs.dtype)
        if classes == "present" and fg.sum() == 0:
            continue
        errors = (fg - probs[:, c]).abs()
        errors_sorted, perm = torch.sort(errors, descending=True, stable=True)
        losses.append(torch.dot(errors_sorted, lovasz_grad(fg[perm])))
    return torch.stack(losses).mean() if losses else probs.sum() * 0.0


def lovasz_reference(probs, labels) -> float:
    """Lovász-softmax from its definition, in O(P^2): the slow reference of tests and benchmarks.

    The Lovász extension of a set function at the errors ``m`` is the integral over thresholds
    ``t`` in [0, 1] of the function at the set ``{i : m_i >= t}``; here the function is the Jaccard
    loss of one class when the points of that set are mispredicted, averaged over the classes
    present. Independent of the sorted form in :func:`lovasz_softmax`.

    Parameters
    ----------
    probs : array_like, shape (P, C)
    labels : array_like of int, shape (P,)

    Returns
    -------
    float
    """
    import numpy as np

    probs = np.asarray(probs, float)
    labels = np.asarray(labels)
    losses = []
    for c in range(probs.shape[1]):
        fg = labels == c
        if not fg.any():
            continue
        m = np.abs(fg.astype(float) - probs[:, c])
        ts = np.unique(np.concatenate([[0.0], m]))
        total = 0.0
        for j in range(1, len(ts)):
            wrong = m >= ts[j]
            total += (ts[j] - ts[j - 1]) * (1.0 - (fg & ~wrong).sum() / (fg | wrong).sum())
        losses.append(total)
    return float(np.mean(losses))


class SegLoss(torch.nn.Module):
    """``ce_weight * CE + lovasz_weight * Lovász-softmax`` on logits ``(B, C, N)`` or ``(P, C)``.

    Parameters
    ----------
    ce_weight, lovasz_weight : float
        The weights of the two terms (the paper: 1 and 1).
    class_weights : array_like, shape (C,), optional
        Weights of the cross entropy per class (the Lovász term is unweighted).
    ignore_index : int
        Label left out of both terms (the paper: -1).
    """

    def __init__(self, *, ce_weight: float = 1.0, lovasz_weight: float = 1.0, class_weights=None,
                 ignore_index: int = IGNORE_INDEX):
        super().__init__()
        self.ce_weight, self.lovasz_weight, self.ignore_index = float(ce_weight), float(lovasz_weight), int(ignore_index)
        w = None if class_weights is None else torch.as_tensor(class_weights, dtype=torch.float32)
        self.ce = torch.nn.CrossEntropyLoss(weight=w, ignore_index=self.ignore_index)

    def forward(self, logits, labels):
        """The weighted sum of cross entropy and Lovász-softmax.

        Parameters
        ----------
        logits : (B, C, N) or (P, C) tensor
        labels : (B, N) or (P,) long tensor

        Returns
        -------
        torch.Tensor
            A scalar.
        """
        if logits.dim() == 3:
            logits = logits.permute(0, 2, 1).reshape(-1, logits.shape[1])
            labels = labels.reshape(-1)
        loss = logits.new_zeros(())
        if self.ce_weight:
            loss = loss + self.ce_weight * self.ce(logits, labels)
        if self.lovasz_weight:
            loss = loss + self.lovasz_weight * lovasz_softmax(logits.softmax(-1), labels, ignore_index=self.ignore_index)
        return loss


__all__ = ["lovasz_grad", "lovasz_softmax", "lovasz_reference", "SegLoss"]
