"""Adjacent Mesh Tokenization (AMT), as MeshAnything V2 defines it, with the resolution as a parameter.

A mesh in ``[-0.5, 0.5]^3`` becomes a token sequence:

1. **Quantise** every coordinate to ``resolution`` levels, ``q = clip(round((x + 0.5) r - 0.5), 0, r - 1)``
   (MeshAnything V2: ``r = 128``; SynVA-A2: ``r = 256``), merge vertices that fall together, drop
   degenerate and duplicate faces and unreferenced vertices.
2. **Sort** the vertices by ``(z, y, x)`` (z most significant), renumber the faces, sort the three
   indices inside each face ascending (the winding is not kept: AMT does not encode it), then sort
   the faces lexicographically.
3. **Encode strips**: a strip starts with the first unvisited face and emits its three vertices;
   while some unvisited face holds the last two emitted vertices, the one with the smallest third
   vertex index is visited and only that third vertex is emitted; otherwise a separator ends the
   strip and the next one starts at the first unvisited face.
4. **Tokens**: each emitted vertex is its three quantised coordinates ``x, y, z``; the separator is
   ``r``; everything is shifted by 3 after the special tokens ``BOS 0, EOS 1, PAD 2`` (vocabulary
   ``r + 4``).

Decoding rebuilds every face from the two vertices emitted before it in its strip, so the round trip
returns the quantised mesh's face set exactly. A face adjacent to the previous one costs 3 tokens
instead of the naive 9.

Why hand-written: MeshAnything V2's own script (``adjacent_mesh_tokenization.py``) uses networkx
common-neighbour queries and a linear face search per step; it only measures the ratio and has no
decoder. Here a dictionary of sorted face triples and per-vertex neighbour sets gives the same
sequence (tested against a brute-force search in ``tests/test_a2.py``) in linear time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SynVAInputError, check_int
from ..geometry.topology import extract_submesh

BOS, EOS, PAD = 0, 1, 2
#: the shift of coordinates and separator after the special tokens
OFFSET = 3


def vocab_size(resolution: int) -> int:
    """The vocabulary size: ``resolution`` coordinate levels, the separator and the three special tokens.

    Parameters
    ----------
    resolution : int

    Returns
    -------
    int
    """
    return resolution + 1 + OFFSET


def separator(resolution: int) -> int:
    """The (shifted) strip separator token.

    Parameters
    ----------
    resolution : int

    Returns
    -------
    int
    """
    return resolution + OFFSET


def quantize(vertices, resolution: int = 256) -> np.ndarray:
    """Coordinates in ``[-0.5, 0.5]`` to integer levels from 0 to ``resolution - 1`` (MeshAnything V2's rule).

    Parameters
    ----------
    vertices : (n, 3) float
    resolution : int

    Returns
    -------
    (n, 3) int64
        ``clip(round((x + 0.5) r - 0.5), 0, r - 1)``.
    """
    check_int("resolution", resolution, lo=2)
    v = np.asarray(vertices, float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SynVAInputError(f"vertices must be (n, 3), got shape {v.shape}")
    if not np.isfinite(v).all():
        raise SynVAInputError("vertices must be finite")
    if v.size and (v.min() < -0.5 - 1e-9 or v.max() > 0.5 + 1e-9):
        raise SynVAInputError(f"vertices must lie in [-0.5, 0.5] (got [{v.min():.4f}, {v.max():.4f}]); "
                              "normalise first (tokenize(..., normalize=True))")
    return np.clip(np.round((v + 0.5) * resolution - 0.5), 0, resolution - 1).astype(np.int64)


def dequantize(q, resolution: int = 256) -> np.ndarray:
    """Levels back to coordinates at the bin centres, ``(q + 0.5) / r - 0.5``.

    This is the exact inverse of :func:`quantize` (``quantize(dequantize(q)) == q``). MeshAnything
    V2's ``undiscretize`` returns ``q / r - 0.5``, half a bin low on every axis (and round-half-even
    then maps it back to ``q`` or ``q - 1``); the token sequences are the same either way.

    Parameters
    ----------
    q : (n, 3) int
    resolution : int

    Returns
    -------
    (n, 3) float
    """
    return (np.asarray(q, float) + 0.5) / resolution - 0.5


def normalize_unit_cube(vertices):
    """Centre the bounding box and scale its largest extent to 1 (into ``[-0.5, 0.5]``).

    Parameters
    ----------
    vertices : (n, 3) float

    Returns
    -------
    vertices : (n, 3) float
        In the unit cube.
    center : (3,) float
    scale : float
        ``x = x_unit * scale + center``.
    """
    v = np.asarray(vertices, float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    center = (lo + hi) / 2
    scale = float((hi - lo).max()) or 1.0
    return np.clip((v - center) / scale, -0.5, 0.5), center, scale


def sort_mesh(vertices, faces, resolution: int = 256):
    """Quantise, clean and sort a mesh as AMT needs it (steps 1 and 2 of the module doc).

    Parameters
    ----------
    vertices : (n, 3) float
        In ``[-0.5, 0.5]``.
    faces : (m, 3) int
    resolution : int

    Returns
    -------
    levels : (n, 3) int64
        Quantised vertices sorted by (z, y, x).
    faces : (m, 3) int64
        Faces with ascending indices, sorted lexicographically.
    """
    q = quantize(vertices, resolution)
    f = np.asarray(faces, np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise SynVAInputError(f"faces must be (m, 3), got shape {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= len(q)):
        raise SynVAInputError(f"faces index vertices 0..{len(q) - 1}, got {f.min()}..{f.max()}")
    # merge vertices with equal levels; ids follow the (z, y, x) order directly
    uniq, inverse = np.unique(q[:, ::-1], axis=0, return_inverse=True)  # rows sorted by z, then y, then x
    levels = uniq[:, ::-1]
    f = np.sort(inverse.reshape(-1)[f], axis=1)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2])]  # degenerate after merging
    f = np.unique(f, axis=0)  # duplicates dropped, rows sorted lexicographically
    return extract_submesh(levels, f)[:2]  # order-preserving, so the faces stay sorted


def strips(faces, *, return_strip_of_face: bool = False):
    """Step 3 of the module doc: the strips.

    Parameters
    ----------
    faces : (m, 3) int
        As :func:`sort_mesh` returns them.
    return_strip_of_face : bool
        Also return the strip number of every face (to draw the strips).

    Returns
    -------
    emitted : (k,) int64
        The emitted vertex ids, ``-1`` for a separator.
    strip_of_face : (m,) int64
        Only with ``return_strip_of_face``.
    """
    f = np.asarray(faces, np.int64)
    index = {tuple(map(int, t)): i for i, t in enumerate(f)}
    neigh: dict = {}
    for a, b, c in f.tolist():
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
            neigh.setdefault(x, set()).update((y, z))
    visited = np.zeros(len(f), bool)
    seq: list = []
    strip_of = np.full(len(f), -1, np.int64)
    n_strip = -1
    nxt = 0  # first unvisited face (faces are visited in order only at strip starts)
    left = len(f)
    while left:
        if not seq or seq[-1] == -1:
            while visited[nxt]:
                nxt += 1
            visited[nxt] = True
            n_strip += 1
            strip_of[nxt] = n_strip
            left -= 1
            seq.extend(int(x) for x in f[nxt])
            continue
        a, b = seq[-2], seq[-1]
        step = None
        for c in sorted(neigh[a] & neigh[b]):
            j = index.get(tuple(sorted((a, b, c))))
            if j is not None and not visited[j]:
                step = (c, j)
                break
        if step is None:
            seq.append(-1)
        else:
            visited[step[1]] = True
            strip_of[step[1]] = n_strip
            left -= 1
            seq.append(step[0])
    return (seq, strip_of) if return_strip_of_face else seq


@dataclass(frozen=True)
class Tokenized:
    """A mesh as AMT tokens.

    Attributes
    ----------
    tokens : (t,) int64
        Shifted tokens, without BOS / EOS.
    levels : (n, 3) int64
        The quantised, sorted vertices.
    faces : (m, 3) int64
        The cleaned, sorted faces (ascending indices).
    resolution : int
    center, scale :
        The normalisation applied (``x = x_unit * scale + center``; 0 and 1 without ``normalize``).
    """

    tokens: np.ndarray
    levels: np.ndarray
    faces: np.ndarray
    resolution: int
    center: np.ndarray
    scale: float

    @property
    def tokens_per_face(self) -> float:
        """Sequence length per face."""
        return len(self.tokens) / max(1, len(self.faces))

    @property
    def ratio_to_naive(self) -> float:
        """Sequence length over the naive 9 tokens per face (MeshAnything V2 reports about 0.5)."""
        return self.tokens_per_face / 9.0


def tokenize(vertices, faces, resolution: int = 256, *, normalize: bool = False) -> Tokenized:
    """AMT tokens of a triangle mesh (see the module doc).

    Parameters
    ----------
    vertices : (n, 3) float
        In ``[-0.5, 0.5]`` unless ``normalize``.
    faces : (m, 3) int
    resolution : int
        Quantisation levels per axis (256 in SynVA-A2, 128 in MeshAnything V2).
    normalize : bool
        Centre the bounding box and scale its largest extent to 1 first.

    Returns
    -------
    Tokenized
        The shifted tokens (without BOS and EOS), the sorted quantised mesh and the normalisation.
    """
    v = np.asarray(vertices, float)
    center, scale = np.zeros(3), 1.0
    if normalize:
        v, center, scale = normalize_unit_cube(v)
    levels, f = sort_mesh(v, faces, resolution)
    seq = strips(f)
    sep = separator(resolution)
    out = np.empty(sum(1 if s < 0 else 3 for s in seq), np.int64)
    k = 0
    for s in seq:
        if s < 0:
            out[k] = sep
            k += 1
        else:
            out[k:k + 3] = levels[s] + OFFSET
            k += 3
    return Tokenized(out, levels, f, resolution, center, scale)


def detokenize(tokens, resolution: int = 256, *, strict: bool = False):
    """Rebuild a mesh from AMT tokens (special tokens are skipped at the ends).

    Every vertex after the first two of a strip closes a face with the two before it. A malformed
    sequence (a coordinate triple cut short, a separator before a strip's third vertex) ends the
    decoding there, as MeshAnything V2's decoder does, or raises with ``strict``.

    Parameters
    ----------
    tokens : sequence of int
    resolution : int
    strict : bool
        Raise :class:`~synva_lite.errors.SynVAInputError` on a malformed sequence instead of
        stopping there.

    Returns
    -------
    vertices : (n, 3) float
        Dequantised and merged (equal levels are one vertex).
    faces : (m, 3) int64
        In emission order, wound as emitted (``prev2, prev1, new``).
    """
    t = np.asarray(tokens, np.int64).reshape(-1)
    sep = separator(resolution)
    t = t[(t != BOS) & (t != PAD)]
    if (t == EOS).any():
        t = t[: int(np.argmax(t == EOS))]
    tris, strip, coords = [], [], []

    def fail(msg):
        if strict:
            raise SynVAInputError(f"malformed AMT sequence: {msg}")

    for tok in t.tolist():
        if tok == sep:
            if coords or len(strip) < 3:
                fail("separator inside a vertex or before a strip's third vertex")
                break
            strip = []
            continue
        if not OFFSET <= tok < sep:
            fail(f"token {tok} is not a coordinate")
            break
        coords.append(tok - OFFSET)
        if len(coords) == 3:
            strip.append(tuple(coords))
            coords = []
            if len(strip) >= 3:
                tris.append((strip[-3], strip[-2], strip[-1]))
    else:
        if coords:
            fail("the sequence ends inside a vertex")
        if 0 < len(strip) < 3:
            fail("the last strip has fewer than three vertices")
    if not tris:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    corners = np.asarray(tris, np.int64).reshape(-1, 3)
    levels, inverse = np.unique(corners, axis=0, return_inverse=True)
    return dequantize(levels, resolution), inverse.reshape(-1, 3).astype(np.int64)


def face_set(vertices, faces, resolution: int = 256) -> set:
    """The faces as unordered triples of quantised vertices (to compare two meshes exactly).

    Parameters
    ----------
    vertices : (n, 3) float
        In ``[-0.5, 0.5]`` (clipped).
    faces : (m, 3) int
    resolution : int

    Returns
    -------
    set of frozenset
    """
    q = quantize(np.clip(np.asarray(vertices, float), -0.5, 0.5), resolution)
    return face_set_levels(q, faces)


def face_set_levels(levels, faces) -> set:
    """:func:`face_set` of vertices already quantised.

    Parameters
    ----------
    levels : (n, 3) int
    faces : (m, 3) int

    Returns
    -------
    set of frozenset
    """
    q = np.asarray(levels, np.int64)
    return {frozenset(map(tuple, q[f])) for f in np.asarray(faces, np.int64)}


__all__ = ["BOS", "EOS", "PAD", "OFFSET", "vocab_size", "separator", "quantize", "dequantize", "normalize_unit_cube",
           "sort_mesh", "strips", "Tokenized", "tokenize", "detokenize", "face_set",
           "face_set_levels"]
