"""Structure checks of surface files before any C reader sees them.

VTK's PLY reader kills the whole Python process with a segmentation fault on a truncated binary PLY,
and its other readers return part of a damaged file without a word. :func:`check_surface_file`
reads a PLY or STL file's header and checks the counts it declares against the bytes that are
there, so that :func:`synva_lite.io.read_surface` can refuse a damaged file with a
:class:`~synva_lite.errors.SynVAFormatError`. Hand-written because no library on the registry
checks a PLY's declared counts without reading (and allocating) the whole body first; it is tested
against trimesh's and VTK's readers on intact files and on every truncation of a small one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import SynVAFormatError

_PLY_SIZES = {"char": 1, "int8": 1, "uchar": 1, "uint8": 1, "short": 2, "int16": 2, "ushort": 2, "uint16": 2,
              "int": 4, "int32": 4, "uint": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def _ply_header(data: bytes, where: str):
    """Parse a PLY header: (format, [(element, count, [(kind, type, count_type)])], body offset)."""
    if not data.startswith(b"ply") or data[3:4] not in (b"\n", b"\r"):
        raise SynVAFormatError(f"{where}: not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header", 0, 1 << 20)
    if end < 0:
        raise SynVAFormatError(f"{where}: damaged PLY header (no end_header)")
    nl = data.find(b"\n", end)
    body = len(data) if nl < 0 else nl + 1
    fmt, elements = None, []
    for ln in data[:end].decode("ascii", "replace").splitlines()[1:]:
        parts = ln.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        try:
            if parts[0] == "format":
                fmt = parts[1]
            elif parts[0] == "element":
                count = int(parts[2])
                if count < 0:
                    raise ValueError
                elements.append((parts[1], count, []))
            elif parts[0] == "property" and elements:
                if parts[1] == "list":
                    if parts[2] not in _PLY_SIZES or parts[3] not in _PLY_SIZES:
                        raise ValueError
                    elements[-1][2].append(("list", parts[3], parts[2]))
                elif parts[1] in _PLY_SIZES:
                    elements[-1][2].append(("scalar", parts[1], None))
                else:
                    raise ValueError
            else:
                raise ValueError
        except (IndexError, ValueError):
            raise SynVAFormatError(f"{where}: damaged PLY header line {ln.strip()!r}") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise SynVAFormatError(f"{where}: unknown PLY format {fmt!r}")
    return fmt, elements, body


def _ply_binary_size(data: bytes, fmt: str, elements, off: int, where: str) -> int:
    """The offset where the binary body of a PLY ends, walking list properties (vectorised when every
    list of an element has the same length, as triangle meshes do)."""
    order = "<" if fmt == "binary_little_endian" else ">"
    byteorder = "little" if order == "<" else "big"
    for name, count, props in elements:
        if count == 0:
            continue
        if all(k == "scalar" for k, _, _ in props):
            off += count * sum(_PLY_SIZES[t] for _, t, _ in props)
            continue
        # assume every list of this element is as long as the first one, then check that assumption
        row, layout, pos = 0, [], off
        for kind, t, ct in props:
            if kind == "list":
                if pos + _PLY_SIZES[ct] > len(data):
                    raise SynVAFormatError(f"{where}: truncated (the header announces {count} {name} rows)")
                n = int.from_bytes(data[pos:pos + _PLY_SIZES[ct]], byteorder)
                layout.append((row, _PLY_SIZES[ct], n))
                row += _PLY_SIZES[ct] + n * _PLY_SIZES[t]
                pos += _PLY_SIZES[ct] + n * _PLY_SIZES[t]
            else:
                row += _PLY_SIZES[t]
                pos += _PLY_SIZES[t]
        if off + count * row > len(data):
            raise SynVAFormatError(f"{where}: truncated ({len(data)} bytes; the header announces {count} {name} "
                                   f"rows, at least {off + count * row} bytes)")
        block = np.frombuffer(data, dtype=np.uint8, count=count * row, offset=off).reshape(count, row)
        uniform = True
        for start, size, n in layout:
            got = block[:, start:start + size].copy().view(f"{order}u{size}").ravel()
            uniform &= bool(np.all(got == n))
        if uniform:
            off += count * row
            continue
        for _ in range(count):  # lists of different lengths (polygons): walk row by row
            for kind, t, ct in props:
                if kind == "list":
                    if off + _PLY_SIZES[ct] > len(data):
                        raise SynVAFormatError(f"{where}: truncated inside the {name} rows")
                    n = int.from_bytes(data[off:off + _PLY_SIZES[ct]], byteorder)
                    off += _PLY_SIZES[ct] + n * _PLY_SIZES[t]
                else:
                    off += _PLY_SIZES[t]
        if off > len(data):
            raise SynVAFormatError(f"{where}: truncated inside the {name} rows")
    return off


def check_surface_file(path, *, name: str = "mesh") -> None:
    """Check a PLY or STL file's structure against its size before a C reader sees it.

    VTK's PLY reader kills the whole Python process on a truncated binary PLY, and its other readers
    return part of a damaged file without a word. This reads the header and checks the declared
    counts against the bytes that are there (exactly, for binary PLY and STL; rows of numbers, for
    ASCII PLY). Other formats pass unchecked.

    Parameters
    ----------
    path : str or Path
    name : str
        The argument name in messages.

    Raises
    ------
    SynVAFormatError
        Naming the file and what is wrong with it.
    """
    p = Path(path)
    where = f"{name}: {p}"
    suffix = p.suffix.lower()
    if suffix not in (".ply", ".stl"):
        return
    data = p.read_bytes()
    if not data:
        raise SynVAFormatError(f"{where} is empty (0 bytes)")
    if suffix == ".stl":
        if len(data) >= 84:
            n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
            if len(data) == 84 + 50 * n:
                if n == 0:
                    raise SynVAFormatError(f"{where} holds no triangles")
                return
        head = data[:512].lstrip().lower()
        if not head.startswith(b"solid"):
            raise SynVAFormatError(f"{where}: damaged STL ({len(data)} bytes: neither a binary STL, whose size "
                                   "is 84 + 50 x its triangle count, nor an ASCII one)")
        text = data.lower()
        if b"endsolid" not in text[-1024:] or text.count(b"endfacet") != text.count(b"facet normal"):
            raise SynVAFormatError(f"{where}: truncated ASCII STL (no endsolid, or a facet cut short)")
        return
    fmt, elements, off = _ply_header(data, where)
    if fmt != "ascii":
        end = _ply_binary_size(data, fmt, elements, off, where)
        if end > len(data):
            raise SynVAFormatError(f"{where}: truncated ({len(data)} bytes; the header announces {end})")
        return
    rows = data[off:].split(b"\n")
    rows = [r for r in rows if r.strip()]
    need = sum(c for _, c, _ in elements)
    if len(rows) < need:
        raise SynVAFormatError(f"{where}: truncated ASCII PLY ({len(rows)} rows; the header announces {need})")
    i = 0
    for ename, count, props in elements:
        if count and all(k == "scalar" for k, _, _ in props):
            for r in (rows[i], rows[i + count - 1]):
                if len(r.split()) != len(props):
                    raise SynVAFormatError(f"{where}: damaged ASCII PLY ({ename} row {r[:60]!r} has "
                                           f"{len(r.split())} values, the header announces {len(props)})")
        i += count


__all__ = ["check_surface_file"]
