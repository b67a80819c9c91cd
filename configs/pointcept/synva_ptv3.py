# Pointcept configuration of the paper's downstream task (Appendix "Downstream Task"): Point
# Transformer V3 segmenting vessel / aneurysm / ostium on SynVA samples or converted real cases.
#
#   synva export pointcept DATASET data/synva            # a dataset folder (its split.json)
#   synva export pointcept REAL data/intra --split data_fetch/splits/intra_annotated.json
#   cp configs/pointcept/synva_ptv3.py Pointcept/configs/synva/semseg-pt-v3m1-0-synva.py
#   sh scripts/train.sh -g 1 -d synva -c semseg-pt-v3m1-0-synva -n synva-ptv3   (in Pointcept)
#
# The export writes <split>/<id>/{coord,normal,segment}.npy, the layout of Pointcept's
# DefaultDataset. Splits: "train" and "test" from split.json; a "val" part when the split names one
# (otherwise validate on "test" by setting VAL_SPLIT below). The values below are the paper's;
# tests/test_segmentation.py checks them against synva_lite's CPU recipe (TrainParams,
# AugmentParams), so that both train the same way. This file is read by Pointcept, not imported
# by synva_lite.

_base_ = ["../_base_/default_runtime.py"]

DATA_ROOT = "data/synva"
VAL_SPLIT = "val"
NAMES = ["vessel", "aneurysm", "ostium"]
GRID = 0.01  # voxel of the grid sampling, normalised units (samples lie in [-1, 1])

# runtime
batch_size = 4  # the paper: 4 (6 for the 100 % real-data run)
num_worker = 8
mix_prob = 0.0
empty_cache = False
enable_amp = True
amp_dtype = "bfloat16"
evaluate = True
epoch = 100
eval_epoch = 100
clip_grad = 1.0

model = dict(
    type="DefaultSegmentorV2",
    num_classes=len(NAMES),
    backbone_out_channels=64,
    backbone=dict(
        type="PT-v3m1",
        in_channels=6,  # coordinates and normals
        order=("z", "z-trans", "hilbert", "hilbert-trans"),
        stride=(2, 2, 2, 2),
        enc_depths=(2, 2, 2, 6, 2),
        enc_channels=(32, 64, 128, 256, 512),
        enc_num_head=(2, 4, 8, 16, 32),
        enc_patch_size=(1024, 1024, 1024, 1024, 1024),
        dec_depths=(2, 2, 2, 2),
        dec_channels=(64, 64, 128, 256),
        dec_num_head=(4, 4, 8, 16),
        dec_patch_size=(1024, 1024, 1024, 1024),
        mlp_ratio=4,
        qkv_bias=True,
        qk_scale=None,
        attn_drop=0.0,
        proj_drop=0.0,
        drop_path=0.3,
        shuffle_orders=True,
        pre_norm=True,
        enable_rpe=False,
        enable_flash=True,
        upcast_attention=False,
        upcast_softmax=False,
        cls_mode=False,
    ),
    criteria=[
        dict(type="CrossEntropyLoss", loss_weight=1.0, ignore_index=-1),
        dict(type="LovaszLoss", mode="multiclass", loss_weight=1.0, ignore_index=-1),
    ],
)

optimizer = dict(type="AdamW", lr=0.0005, weight_decay=0.05)
scheduler = dict(type="OneCycleLR", max_lr=[0.0005, 0.00005], pct_start=0.05, anneal_strategy="cos",
                 div_factor=10.0, final_div_factor=1000.0)
param_dicts = [dict(keyword="block", lr=0.00005)]  # the transformer blocks: a tenth of the base rate

_feat = dict(type="Collect", keys=("coord", "grid_coord", "segment"), feat_keys=("coord", "normal"))
# after the augmentation: one point per voxel, centred again, tensors with coordinates and normals
_voxelise = [
    dict(type="GridSample", grid_size=GRID, hash_type="fnv", mode="train", return_grid_coord=True),
    dict(type="CenterShift", apply_z=False),
    dict(type="ToTensor"),
    _feat,
]
data = dict(
    num_classes=len(NAMES),
    ignore_index=-1,
    names=NAMES,
    train=dict(
        type="DefaultDataset",
        split="train",
        data_root=DATA_ROOT,
        transform=[
            dict(type="CenterShift", apply_z=True),
            dict(type="RandomDropout", dropout_ratio=0.2, dropout_application_ratio=0.2),
            dict(type="RandomRotate", angle=[-1, 1], axis="z", center=[0, 0, 0], p=0.5),
            dict(type="RandomRotate", angle=[-1 / 64, 1 / 64], axis="x", p=0.5),
            dict(type="RandomRotate", angle=[-1 / 64, 1 / 64], axis="y", p=0.5),
            dict(type="RandomScale", scale=[0.9, 1.1]),
            dict(type="RandomFlip", p=0.5),
            dict(type="RandomJitter", sigma=0.005, clip=0.02),
            *_voxelise,
        ],
        test_mode=False,
    ),
    val=dict(
        type="DefaultDataset",
        split=VAL_SPLIT,
        data_root=DATA_ROOT,
        transform=[dict(type="CenterShift", apply_z=True), *_voxelise],
        test_mode=False,
    ),
    test=dict(
        type="DefaultDataset",
        split="test",
        data_root=DATA_ROOT,
        transform=[dict(type="CenterShift", apply_z=True)],
        test_mode=True,
        test_cfg=dict(
            voxelize=dict(type="GridSample", grid_size=GRID, hash_type="fnv", mode="test", return_grid_coord=True),
            crop=None,
            post_transform=[
                dict(type="CenterShift", apply_z=False),
                dict(type="ToTensor"),
                dict(type="Collect", keys=("coord", "grid_coord", "index"), feat_keys=("coord", "normal")),
            ],
            aug_transform=[[dict(type="RandomScale", scale=[1, 1])]],
        ),
    ),
)
