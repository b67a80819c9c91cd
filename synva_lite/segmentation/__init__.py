"""The segmentation downstream task: vertex labels 0 vessel / 1 aneurysm / 2 ostium (needs ``[learn]``).

- :class:`SegNet` (a compact EdgeConv), :class:`DGCNN` and :class:`PointNet2` (PointNet++) --
  networks that train on 2 CPU cores, chosen by ``TrainParams.backbone`` (:func:`build_model`);
- :func:`train`, :func:`evaluate`, :func:`predict`, :func:`predict_surface` -- the paper's recipe
  (CE + Lovász, AdamW with a one-cycle schedule, Pointcept's augmentation and grid sampling);
- :mod:`.metrics` (mIoU, mAcc, allAcc as Pointcept), :mod:`.losses`, :mod:`.transforms`,
  :mod:`.data` (clouds in memory, the stratified real split), :mod:`.protocol` (the paper's eleven
  training configurations on real test cases);
- :func:`save_model` / :func:`load_model` -- one atomic checkpoint file.

For the paper's model (Point Transformer V3 on a GPU), export with ``synva export pointcept`` and
use ``configs/pointcept/synva_ptv3.py``.
"""

from .data import Cloud, fraction, holdout, load_clouds, stratified_split
from .losses import SegLoss, lovasz_softmax
from .metrics import CLASS_NAMES, confusion, iou_from_confusion, scores
from .model import SegNet
from .backbones import DGCNN, PointNet2, build_model
from .train import TrainParams, evaluate, load_model, predict, predict_surface, save_model, train
from .transforms import AugmentParams, augment, grid_sample

__all__ = ["SegNet", "DGCNN", "PointNet2", "build_model", "predict_surface", "TrainParams", "AugmentParams", "train",
           "evaluate", "predict", "save_model", "load_model",
           "confusion", "scores", "iou_from_confusion", "CLASS_NAMES", "SegLoss", "lovasz_softmax", "augment",
           "grid_sample", "Cloud", "load_clouds", "stratified_split", "fraction", "holdout"]
