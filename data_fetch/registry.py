"""Where the public datasets live, what they are called on disk, and their recorded checksums.

``synva fetch NAME`` puts each into the data root (:mod:`synva_lite.data`). Single files from public
repositories are pinned to a commit (``raw.githubusercontent.com/<repo>/<commit>/<path>``) with the
SHA-256 of the file at that commit; ``extract: False`` files are placed as they are, archives unpacked.

``sha256: None`` means the checksum has not been pinned in this repository yet (we could not
download the archive from the build machines): the first ``synva fetch`` then needs
``--allow-unpinned``, prints the checksum it computed so that it can be recorded here, and records it
in the data root (``.synva-checksums.json``); every later fetch into that root is checked against
the recorded value, without the flag. The AneuX archive names are those its public users refer to (``data-v1.0``, ``models-v1.0``)
and are unverified against the Zenodo record for the same reason. A dataset marked ``manual`` needs a sign-up form or a browser download; its archive (or
unpacked folder) is imported with ``--from``.
"""

from __future__ import annotations

from synva_lite.errors import SynVAInputError

DATASETS = {
    "aneux": {
        "title": "AneuX morphology database (Juchler, Bijlenga, Hirsch)",
        "landing": "https://doi.org/10.5281/zenodo.6678442",
        "license": "CC BY 4.0",
        "manual": False,
        "files": [
            {"name": "data-v1.0.zip", "url": "https://zenodo.org/records/6678442/files/data-v1.0.zip?download=1",
             "sha256": None},
            {"name": "models-v1.0.zip", "url": "https://zenodo.org/records/6678442/files/models-v1.0.zip?download=1",
             "sha256": None},
        ],
        "layout": "data-v1.0/data/{clinical.csv, morpho-per-cut.csv}; "
                  "models-v1.0/models/{vessels,aneurysms}/original/*.vtp (domes: <dataset>_<cut>.vtp)",
    },
    "intra": {
        "title": "IntrA: 3D intracranial aneurysm dataset (Yang et al., CVPR 2020)",
        "landing": "https://github.com/intra3d2019/IntrA",
        "license": "research use (no licence stated; internal testing only)",
        "manual": True,
        "note": "IntrA is distributed through a Google Drive folder linked from its README, with a request to "
                "fill in a form; download IntrA.zip (or .rar) in a browser and pass it with --from.",
        "files": [{"name": "IntrA.zip", "url": None, "sha256": None}],
        "layout": "IntrA/annotated/{obj/AN<k>_full.obj, ad/AN<k>-_norm.ad}; IntrA/generated/{vessel,aneurysm}/{obj,ad}",
    },
    "vmtk4aneurysms": {
        "title": "vmtk4aneurysms example vascular models (Lessa)",
        "landing": "https://github.com/iagolessa/vmtk4aneurysms",
        "license": "GPL-3.0 (the repository's licence)",
        "manual": False,
        "files": [
            {"name": n, "extract": False, "sha256": h,
             "url": "https://raw.githubusercontent.com/iagolessa/vmtk4aneurysms/"
                    f"a2131346ebcd756ab473e0c30d907b1405d088f9/tests/example-data/{n}"}
            for n, h in (("aneurysm_vascular_model.stl", "132f3e93f760d0613b6902b58d2ec2c539c5a213354200163eba43ed1318a936"),
                         ("aneurysm_model_healthy_vasculature.stl",
                          "f45ade2b70dedc27070be450499a4368d4d9cc589d25e7796afcb1bd04a55c4d"))
        ],
        "layout": "aneurysm_vascular_model.stl (3 open ends), aneurysm_model_healthy_vasculature.stl (the same "
                  "vessel without the aneurysm)",
    },
    "aneurisk": {
        "title": "An Aneurisk-derived internal carotid artery with an aneurysm (VaMPy's example model)",
        "landing": "https://github.com/KVSlab/VaMPy",
        "license": "GPL-3.0 (VaMPy); the geometry is a modified Aneurisk case C0015 (Aneurisk data: CC BY-NC 3.0)",
        "manual": False,
        "files": [
            {"name": "artery.vtp", "extract": False,
             "sha256": "475e8df73ecdd5be6d1284ae4077f16d444ef49723b6ded2812ba61f7539f1d9",
             "url": "https://raw.githubusercontent.com/KVSlab/VaMPy/9b4bd9de58e3ab6870cf7a87c5f0f5724a761707/"
                    "models/artery/artery.vtp"},
            {"name": "artery_test.stl", "extract": False,
             "sha256": "60266e9a90b4d32523b8b71740f52554efc3ce3391bb615191607049c9a88700",
             "url": "https://raw.githubusercontent.com/KVSlab/VaMPy/9b4bd9de58e3ab6870cf7a87c5f0f5724a761707/"
                    "tests/test_data/artery/artery.stl"},
        ],
        "layout": "artery.vtp (XML PolyData, 3 open boundary loops), artery_test.stl (a small ASCII STL)",
    },
    "cmha": {
        "title": "CMHA: cerebrovascular morphology and hemodynamics of aneurysms (Song et al., 2024)",
        "landing": None,
        "license": "see the dataset record",
        "manual": True,
        "note": "CMHA is hosted on figshare (see the data availability statement of Song et al., 2024); we could "
                "not reach the record from the build machines to pin a direct URL, so download its archive in a "
                "browser and pass it with --from (or give a mirror with --mirror).",
        "files": [{"name": "CMHA.zip", "url": None, "sha256": None}],
        "layout": "<patient>/{<patient>.stl (artery + aneurysm), <patient>_aneurysm.stl}; morphology CSV whose "
                  "second row holds variable codes",
    },
}


def dataset_info(name: str) -> dict:
    """The registry entry of dataset ``name`` (a copy), or a SynVAInputError listing the known names.

    Parameters
    ----------
    name : str

    Returns
    -------
    dict
    """
    if name not in DATASETS:
        raise SynVAInputError(f"dataset must be one of {sorted(DATASETS)}, got {name!r}")
    return DATASETS[name]


__all__ = ["DATASETS", "dataset_info"]
