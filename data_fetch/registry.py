"""Where the three public datasets live, what they are called on disk, and their recorded checksums.

``sha256: None`` means the checksum has not been pinned in this repository yet (we could not
download the archive from the build machines): ``synva fetch`` then refuses unless
``--allow-unpinned`` is given, and prints the checksum it computed so that it can be recorded
here. The AneuX archive names are those its public users refer to (``data-v1.0``, ``models-v1.0``)
and are unverified against the Zenodo record for the same reason. A dataset marked ``manual`` needs a sign-up form or a browser download; its archive (or
unpacked folder) is passed with ``--archive``.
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
                "fill in a form; download IntrA.zip (or .rar) in a browser and pass it with --archive.",
        "files": [{"name": "IntrA.zip", "url": None, "sha256": None}],
        "layout": "IntrA/annotated/{obj/AN<k>_full.obj, ad/AN<k>-_norm.ad}; IntrA/generated/{vessel,aneurysm}/{obj,ad}",
    },
    "cmha": {
        "title": "CMHA: cerebrovascular morphology and hemodynamics of aneurysms (Song et al., 2024)",
        "landing": None,
        "license": "see the dataset record",
        "manual": True,
        "note": "CMHA is hosted on figshare (see the data availability statement of Song et al., 2024); we could "
                "not reach the record from the build machines to pin a direct URL, so download its archive in a "
                "browser and pass it with --archive (or give a mirror with --mirror).",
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
