"""SynVA-A2's decoding grammar: what every AMT sequence of a sac obeys, as a hard mask, and the
vertex snapping of :func:`~synva_lite.a2.decoding.decode`.

The token structure (coordinates in triples; a separator or EOS only after a complete vertex of a
strip with at least three vertices) and, as a surface: a face's three vertices differ, no face comes
twice, and no edge holds more than two faces, the prefix's included.
"""

from __future__ import annotations

import numpy as np

from . import tokenizer as T


class GrammarState:
    """The AMT grammar of the continuation (after the prefix's separator), step by step.

    Besides the token structure (coordinates in triples; a separator or EOS only after a complete
    vertex of a strip with three or more), what every sac's sequence obeys as a surface: a face's
    three vertices differ, no face comes twice, and no edge holds more than two faces, the prefix's
    included (:meth:`add_prefix`: a ring edge has its prefix face and takes one sac face; the prefix's
    other edges are the vessel's own and take none).

    Parameters
    ----------
    resolution : int
    """

    def __init__(self, resolution: int):
        self.sep = T.separator(resolution)
        self.coords = 0  # coordinates of the current vertex emitted so far
        self.strip = 0   # complete vertices in the current strip
        self.cur: list = []  # the current vertex's tokens so far
        self.last: list = []  # the strip's last three complete vertices (token triples)
        self.thirds: dict = {}  # an edge (two vertices, unordered) -> the third vertices of its faces
        self.count: dict = {}  # an edge -> its number of faces
        self.full: dict = {}  # a vertex -> the vertices it shares a full (two-face) edge with
        self.ring_edges: set = set()
        self.eos_needs_ring = False  # EOS only once every ring edge has its sac face (add_prefix)

    def _edge(self, a, b, d: int):
        e = frozenset((a, b))
        n = self.count.get(e, 0) + d
        self.count[e] = n
        for x, y in ((a, b), (b, a)):
            if n >= 2:
                self.full.setdefault(x, set()).add(y)
            elif x in self.full:
                self.full[x].discard(y)

    def add_faces(self, faces, *, sign: int = 1):
        """Count faces as emitted (or, with ``sign=-1``, no longer).

        Parameters
        ----------
        faces : iterable of three token triples
        sign : {1, -1}
        """
        for f in faces:
            a, b, c = (tuple(int(t) for t in x) for x in f)
            for (x, y), third in (((a, b), c), ((b, c), a), ((a, c), b)):
                t = self.thirds.setdefault(frozenset((x, y)), set())
                t.add(third) if sign > 0 else t.discard(third)
                self._edge(x, y, sign)

    def add_prefix(self, faces, ring, *, eos_needs_ring: bool = False):
        """The prefix: its faces are emitted already, and only its ring edges take a sac face.

        Parameters
        ----------
        faces : iterable of three token triples
        ring : (k, 3) int
            The ring's vertices as token triples, in order.
        eos_needs_ring : bool
            Allow EOS only once every ring edge has its sac face (a sac closes on the whole ring).
        """
        self.add_faces(faces)
        rv = [tuple(int(t) for t in x) for x in ring]
        ring_edges = {frozenset(e) for e in zip(rv, rv[1:] + rv[:1])}
        self.ring_edges, self.eos_needs_ring = ring_edges, eos_needs_ring
        for e, n in list(self.count.items()):
            if e not in ring_edges and n < 2:
                self._edge(*tuple(e), 2 - n)

    def _blocked(self, a):
        """Vertices that may not join ``a`` in a new face (their edge is full)."""
        return self.full.get(tuple(a), ())

    def snap_ok(self, tokens) -> bool:
        """Whether the last complete vertex may become ``tokens``: a face it closes stays new, with
        three distinct vertices and no edge over two faces.

        Parameters
        ----------
        tokens : sequence of 3 int

        Returns
        -------
        bool
        """
        w = tuple(int(t) for t in tokens)
        before = [tuple(x) for x in self.last[:-1][-2:]]
        if w in before:
            return False
        if self.strip == 2:
            return w not in self._blocked(before[-1])
        if self.strip >= 3:
            a, b = before
            old = [tuple(x) for x in self.last[-3:]]
            self.add_faces([old], sign=-1)  # judge it without the face as it is now
            ok = w not in self.thirds.get(frozenset((a, b)), ()) and w not in self._blocked(a) \
                and w not in self._blocked(b) and self.count.get(frozenset((a, b)), 0) < 2
            self.add_faces([old])
            return ok
        return True

    def replace_vertex(self, tokens):
        """The last complete vertex becomes ``tokens`` (decoding's snapping moved it), and so does the
        face it closed.

        Parameters
        ----------
        tokens : sequence of 3 int
        """
        if self.strip >= 3:
            self.add_faces([self.last[-3:]], sign=-1)
        self.last[-1] = [int(t) for t in tokens]
        if self.strip >= 3:
            self.add_faces([self.last[-3:]])

    def allowed(self, vocab: int, eos_ok: bool) -> np.ndarray:
        """The tokens the grammar allows next.

        Parameters
        ----------
        vocab : int
        eos_ok : bool
            Whether EOS may be chosen now (it is suppressed for ``min_new_tokens``).

        Returns
        -------
        (vocab,) bool
        """
        ok = np.zeros(vocab, bool)
        ok[T.OFFSET:self.sep] = True
        if self.coords == 0 and self.strip >= 2 and self.count.get(frozenset(map(tuple, self.last[-2:])), 0) >= 2:
            ok[T.OFFSET:self.sep] = False  # the strip's last edge is full: it cannot go on
        if self.coords == 2 and self.strip >= 1:
            bad = set(map(tuple, self.last[-2:]))  # a face's three vertices differ
            if self.strip == 1:
                bad |= set(self._blocked(self.last[-1]))
            else:
                a, b = (tuple(x) for x in self.last[-2:])
                bad |= self.thirds.get(frozenset((a, b)), set()) | set(self._blocked(a)) | set(self._blocked(b))
            for w in bad:
                if w[0] == self.cur[0] and w[1] == self.cur[1]:
                    ok[w[2]] = False
        if self.coords == 0 and self.strip >= 3:
            ok[self.sep] = True
            ok[T.EOS] = eos_ok and not (self.eos_needs_ring and self.open_ring_edges())
        return ok

    def open_ring_edges(self) -> int:
        """Ring edges without their sac face yet.

        Returns
        -------
        int
        """
        return sum(self.count.get(e, 0) < 2 for e in self.ring_edges)

    def push(self, tok: int):
        """Advance the state by one emitted token.

        Parameters
        ----------
        tok : int
        """
        if tok == self.sep:
            self.strip = 0
            self.last = []
        elif tok >= T.OFFSET:
            self.coords += 1
            self.cur.append(int(tok))
            if self.coords == 3:
                self.coords, self.strip = 0, self.strip + 1
                self.last = (self.last + [self.cur])[-3:]
                self.cur = []
                if self.strip >= 3:
                    self.add_faces([self.last[-3:]])


def prefix_tokens(case, resolution: int) -> tuple:
    """The prefix's faces and ring as token triples (:meth:`GrammarState.add_prefix`).

    Parameters
    ----------
    case : A2Case
    resolution : int

    Returns
    -------
    faces : (m, 3, 3) int
    ring : (k, 3) int
    """
    pre = T.tokenize(case.prefix_vertices, case.prefix_faces, resolution)
    ring = T.quantize(np.clip(case.prefix_vertices[case.ring], -0.5, 0.5), resolution) + T.OFFSET
    return pre.levels[pre.faces] + T.OFFSET, ring


def grammar_mask(tokens, resolution: int, case=None) -> bool:
    """Whether a continuation obeys the grammar.

    Parameters
    ----------
    tokens : sequence of int
        The tokens after the prefix separator, EOS included or not.
    resolution : int
    case : A2Case, optional
        Its prefix counts (:meth:`GrammarState.add_prefix`).

    Returns
    -------
    bool
    """
    st = GrammarState(resolution)
    if case is not None:
        st.add_prefix(*prefix_tokens(case, resolution))
    V = T.vocab_size(resolution)
    for t in np.asarray(tokens).tolist():
        if not st.allowed(V, True)[t]:
            return False
        if t == T.EOS:
            return True
        st.push(t)
    return True


class Snapper:
    """The vertex snapping of :func:`decode`: the ring's and the decoded vertices' levels, and the
    nearest within a radius (in quantisation levels).

    Parameters
    ----------
    ring : (k, 3) int
        The ring vertices' levels.
    radius : float
        In levels.
    """

    def __init__(self, ring, radius: float):
        self.ring = np.asarray(ring, float)
        self.seen = np.zeros((0, 3))
        self.r2 = float(radius) ** 2
        self.counts = [0, 0]

    def __call__(self, vertex):
        """The levels ``vertex`` becomes (itself when nothing lies within the radius).

        Parameters
        ----------
        vertex : (3,) int

        Returns
        -------
        (3,) int
        """
        v = np.asarray(vertex, float)
        out = v
        for k, pts in enumerate((self.ring, self.seen)):
            if len(pts):
                d = ((pts - v) ** 2).sum(axis=1)
                j = int(np.argmin(d))
                if 0 < d[j] <= self.r2:
                    out = pts[j]
                    self.counts[k] += 1
                    break
                if d[j] == 0:
                    break
        if not ((self.seen == out).all(axis=1).any() or (self.ring == out).all(axis=1).any()):
            self.seen = np.vstack([self.seen, out])
        return out.astype(np.int64)


__all__ = ["GrammarState", "grammar_mask", "prefix_tokens", "Snapper"]
