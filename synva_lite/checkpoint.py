"""Model checkpoints that cannot run code: plain data only, read with ``torch.load(weights_only=True)``.

``torch.load`` with ``weights_only=False`` unpickles arbitrary objects, so a checkpoint from
elsewhere could execute code when a student loads it. Every synva_lite model is saved through
:func:`save_checkpoint`, which writes tensors, numbers, strings, lists and dicts only (numpy arrays
become tensors), atomically; :func:`load_checkpoint` reads with ``weights_only=True`` and refuses a
file that needs anything more, or that is not the expected kind of model.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from ._optional import require
from .errors import SynVAInputError


def to_plain(obj):
    """numpy arrays and scalars -> tensors and Python numbers, recursively; tuples become lists.

    Parameters
    ----------
    obj : nested dicts, lists, arrays and numbers

    Returns
    -------
    The same structure, in plain data.
    """
    torch = require("torch")
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj).copy())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    return obj


def to_arrays(obj):
    """Tensors -> numpy arrays, recursively (the inverse of :func:`to_plain` outside state dicts).

    Parameters
    ----------
    obj : nested dicts, lists and tensors

    Returns
    -------
    The same structure, with arrays.
    """
    torch = require("torch")
    if isinstance(obj, torch.Tensor):
        return obj.numpy()
    if isinstance(obj, dict):
        return {k: to_arrays(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [to_arrays(v) for v in obj]
    return obj


def save_checkpoint(path, payload: dict, *, format: str) -> Path:
    """Write ``payload`` (plus its ``format`` tag) to ``path`` atomically as plain data.

    Parameters
    ----------
    path : str or Path
    payload : dict
    format : str
        The tag :func:`load_checkpoint` checks.

    Returns
    -------
    Path
    """
    torch = require("torch")
    from .io import write_bytes_atomic

    buf = io.BytesIO()
    torch.save(to_plain({"format": format, **payload}), buf)
    return write_bytes_atomic(path, buf.getvalue())


def load_checkpoint(path, *, format: str) -> dict:
    """Read a checkpoint written by :func:`save_checkpoint` whose tag is ``format``.

    Parameters
    ----------
    path : str or Path
    format : str
        The expected tag.

    Returns
    -------
    dict
        The payload.

    Raises
    ------
    SynVAInputError
        When the file is missing, holds pickled objects (it could run code) or is another kind of file.
    """
    torch = require("torch")
    path = Path(path)
    if not path.is_file():
        raise SynVAInputError(f"path: {path} does not exist")
    import zipfile

    with open(path, "rb") as fh:
        head = fh.read(2)
    if not zipfile.is_zipfile(path) and head[:1] != b"\x80":  # neither torch's zip format nor a pickle
        raise SynVAInputError(f"path: {path} is not a readable checkpoint (not a file torch.save wrote: "
                              f"{'empty' if not head else 'its first bytes are ' + repr(head)})")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise SynVAInputError(f"path: {path} holds pickled objects, which a synva_lite checkpoint never does; "
                              "refusing to load it (unpickling could run code)") from exc
    except (RuntimeError, EOFError, OSError, KeyError, ValueError, IndexError, TypeError, AttributeError) as exc:
        # torch.load's errors on a file that is not a checkpoint (a text file gives KeyError)
        raise SynVAInputError(f"path: {path} is not a readable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(ck, dict) or ck.get("format") != format:
        raise SynVAInputError(f"path: {path} is not a {format!r} checkpoint")
    return ck


def n_parameters(model) -> int:
    """The number of trainable numbers (weights and biases) of a torch module.

    Parameters
    ----------
    model : torch.nn.Module

    Returns
    -------
    int
    """
    return int(sum(x.numel() for x in model.parameters() if x.requires_grad))


__all__ = ["save_checkpoint", "load_checkpoint", "to_plain", "to_arrays", "n_parameters"]
