"""Segmentation metrics as Pointcept computes them: accumulated confusion counts, then IoU and accuracy.

Pointcept's ``intersection_and_union`` counts, per class, the points predicted right
(intersection), the points of the class in the truth (target) and in the prediction (output);
the union is ``output + target - intersection``. Its evaluator sums the counts over the whole test
set and reports ``iou_c = I_c / (U_c + 1e-10)``, ``acc_c = I_c / (T_c + 1e-10)``, their means over
the classes (mIoU, mAcc) and ``allAcc = sum I / sum T``. Points whose label is the ignore index
(-1) count nowhere. The counts are the confusion matrix ``C[true, predicted]``:
``I = diag C``, ``T`` its row sums, ``O`` its column sums.
"""

from __future__ import annotations

import numpy as np

from ..errors import SynVAInputError

CLASS_NAMES = ("vessel", "aneurysm", "ostium")
IGNORE_INDEX = -1
_EPS = 1e-10


def confusion(pred, target, n_classes: int = len(CLASS_NAMES), *, ignore_index: int = IGNORE_INDEX) -> np.ndarray:
    """Confusion counts ``C[true, predicted]`` (n_classes, n_classes) int64; ``ignore_index`` targets skipped.

    Parameters
    ----------
    pred, target : array_like of int, shape (N,)
        Predicted and true labels in ``0 .. n_classes-1`` (``target`` may hold ``ignore_index``).
    n_classes : int
    ignore_index : int

    Returns
    -------
    numpy.ndarray, shape (n_classes, n_classes), int64
    """
    pred = np.asarray(pred).ravel().astype(np.int64)
    target = np.asarray(target).ravel().astype(np.int64)
    if pred.shape != target.shape:
        raise SynVAInputError(f"pred and target must have the same length, got {pred.shape} and {target.shape}")
    keep = target != ignore_index
    pred, target = pred[keep], target[keep]
    bad = (target < 0) | (target >= n_classes) | (pred < 0) | (pred >= n_classes)
    if bad.any():
        raise SynVAInputError(f"labels must lie in 0..{n_classes - 1} (or be {ignore_index} in target)")
    return np.bincount(target * n_classes + pred, minlength=n_classes ** 2).reshape(n_classes, n_classes)


def scores(c, names=CLASS_NAMES) -> dict:
    """Pointcept's metrics from confusion counts ``C[true, predicted]`` (summed over a test set).

    Parameters
    ----------
    c : array_like, shape (K, K)
        Confusion counts (:func:`confusion`), rows the true classes.
    names : sequence of str
        The K class names.

    Returns
    -------
    dict
        ``miou``, ``macc``, ``allacc`` (fractions in [0, 1]), ``iou`` and ``acc`` per class name,
        and ``intersection``, ``union``, ``target`` counts. A class absent from both truth and
        prediction scores 0, as in Pointcept (its ``1e-10`` guard), and still counts in the means.
    """
    c = np.asarray(c, np.float64)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or c.shape[0] != len(names):
        raise SynVAInputError(f"c must be a square ({len(names)}, {len(names)}) confusion matrix, got {c.shape}")
    inter = np.diag(c)
    target = c.sum(1)
    union = c.sum(0) + target - inter
    iou = inter / (union + _EPS)
    acc = inter / (target + _EPS)
    return {"miou": float(iou.mean()), "macc": float(acc.mean()), "allacc": float(inter.sum() / (target.sum() + _EPS)),
            "iou": dict(zip(names, iou.tolist())), "acc": dict(zip(names, acc.tolist())),
            "intersection": inter.astype(np.int64).tolist(), "union": union.astype(np.int64).tolist(),
            "target": target.astype(np.int64).tolist()}


def iou_from_confusion(c) -> np.ndarray:
    """Per-class IoU = TP / (TP + FP + FN).

    Parameters
    ----------
    c : array_like, shape (K, K)
        Confusion counts ``C[true, predicted]``.

    Returns
    -------
    numpy.ndarray, shape (K,)
        NaN for a class absent from truth and prediction (:func:`scores` gives 0, as Pointcept).
    """
    c = np.asarray(c, float)
    tp = np.diag(c)
    denom = c.sum(0) + c.sum(1) - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, tp / denom, np.nan)


__all__ = ["CLASS_NAMES", "IGNORE_INDEX", "confusion", "scores", "iou_from_confusion"]
