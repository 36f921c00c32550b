"""Mesh files in: one reader for every format, every failure one line naming the file.

``read_mesh(path)`` reads OBJ, STL, PLY, OFF, MSH, VTU and legacy VTK (POLYDATA included,
which meshio does not read) into a checked ``meshio.Mesh``, with its named parts
(:func:`mesh_parts`: a generator's labels, gmsh physical groups). Numpy layer, local (every rank
reads the file itself, so a bad file gives the same error on every rank).
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile

import meshio
import numpy as np

from fem_lb.geometry.simplices import tet_volumes
from fem_lb.parallel import default_comm, info

__all__ = [
    "MeshError",
    "expand_path",
    "mesh_parts",
    "oriented_tetrahedra",
    "read_mesh",
    "read_vtk_polydata",
]


def _log(msg: str, *args: object) -> None:
    """Log on rank 0 (every rank reads the same file)."""
    info(default_comm(None), msg, *args)


#: meshio cell type -> (linear type, corner nodes) of the higher-order cells taken by their
#: corners
_CORNERS = {
    "tetra10": ("tetra", 4),
    "tetra20": ("tetra", 4),
    "triangle6": ("triangle", 3),
    "triangle10": ("triangle", 3),
}
#: cell types that are annotations (gmsh physical points and lines), dropped
_ANNOTATIONS = {"vertex", "line", "line3", "line4"}
#: cell type prefix -> the dimension of a gmsh physical group of such cells (parts)
_GROUP_DIMS = {"triangle": 2, "tetra": 3}
_BOM = b"\xef\xbb\xbf"
#: legacy VTK data type -> big-endian numpy dtype
_VTK_TYPES = {
    "bit": ">u1",
    "unsigned_char": ">u1",
    "char": ">i1",
    "unsigned_short": ">u2",
    "short": ">i2",
    "unsigned_int": ">u4",
    "int": ">i4",
    "unsigned_long": ">u8",
    "long": ">i8",
    "float": ">f4",
    "double": ">f8",
    "vtktypeint32": ">i4",
    "vtktypeint64": ">i8",
    "vtktypeuint32": ">u4",
    "vtktypeuint64": ">u8",
}


class MeshError(ValueError):
    """A mesh that cannot be used; the message names the source and the offending item."""


def expand_path(path: str | os.PathLike) -> str:
    """``path`` with ``~`` expanded (what a shell would do before fem-lb sees it)."""
    return os.path.expanduser(os.fspath(path))


def read_mesh(
    path: str | os.PathLike, *, linear: bool = False, volume_rtol: float = 1e-12
) -> meshio.Mesh:
    """Read a mesh file and check it.

    ``~`` is expanded; a UTF-8 byte-order mark is skipped; a binary STL is recognised by
    its size (``84 + 50 n``) even when its header starts with ``solid``; legacy VTK
    POLYDATA (ASCII or binary) is read here. Second-order (or third-order) tetrahedra are
    taken by their corner vertices (logged); so are higher-order triangles when ``linear``
    (else they are kept: the surface geometry may be curved). Negatively oriented
    tetrahedra are reoriented (two vertices swapped: a tet's vertex order is not its
    geometry); zero-volume ones are refused.

    Args:
        path: The file.
        linear: Take higher-order triangles by their corners too.
        volume_rtol: A tetrahedron with ``|V|`` below ``volume_rtol`` times its longest
            edge cubed has zero volume.

    Returns:
        The mesh: ``points`` ``(N, 3)`` finite, its cell blocks (one per type; points and
        lines dropped) non-empty with indices in ``0..N-1``, its named parts
        (:func:`mesh_parts`) as ``point_sets``. Other cell types than triangles
        and tetrahedra are kept: the caller refuses them.

    Raises:
        MeshError: One line ``"{path}: <what is wrong>"``.
    """
    name = expand_path(path)
    if not os.path.exists(name):
        raise MeshError(f"{name}: no such file")
    if os.path.isdir(name):
        raise MeshError(f"{name}: is a directory, not a mesh file")
    try:
        with open(name, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise MeshError(f"{name}: cannot read ({exc.strerror or exc})") from None
    if not data.strip():
        raise MeshError(f"{name}: empty mesh (empty file)")
    ext = os.path.splitext(name)[1].lower()
    if data.startswith(_BOM):
        data = data[len(_BOM) :]
    if ext == ".stl" and _is_binary_stl(data):
        mesh = _read_binary_stl(data, name)
    elif ext == ".stl" and not _is_text(data):
        n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0]) if len(data) >= 84 else 0
        raise MeshError(
            f"{name}: truncated or corrupt binary STL ({len(data)} bytes; its header's {n} "
            f"triangles need {84 + 50 * n})"
        )
    elif ext == ".vtk" and _is_polydata(data):
        mesh = read_vtk_polydata(data, name)
    else:
        mesh = _meshio_read(name, data, ext)
    return _checked(mesh, name, linear, volume_rtol)


def mesh_parts(mesh: meshio.Mesh) -> dict[str, np.ndarray]:
    """Named parts of a mesh: name -> the indices of its points (sorted).

    In this order, the first that the mesh has:

    * a generator's labels (``fem_lb.meshes``): ``point_data["part"]`` named by
      ``field_data[name] = [label, 0]``;
    * gmsh physical groups of surfaces and volumes: ``cell_data["gmsh:physical"]`` of the
      triangle and tetrahedron blocks named by ``field_data[name] = [tag, dim]`` (dim 2 or
      3; a part is the points of its cells, so parts that touch share their interface);
    * named point sets (``point_sets``: what :func:`read_mesh` keeps of the above).

    Args:
        mesh: The mesh.

    Returns:
        Part name -> point indices of ``mesh.points`` (empty parts left out; an empty dict
        without names).
    """
    fields = {str(k): np.asarray(v).reshape(-1) for k, v in (mesh.field_data or {}).items()}
    labels = (mesh.point_data or {}).get("part")
    if labels is not None:
        labels = np.asarray(labels).reshape(-1)
        out = {}
        for part, v in fields.items():
            if v.size == 2 and int(v[1]) == 0:
                idx = np.flatnonzero(labels == int(v[0]))
                if idx.size:
                    out[part] = idx
        return out
    tags = (mesh.cell_data or {}).get("gmsh:physical")
    if tags is not None and len(tags) == len(mesh.cells):
        groups = {
            (int(v[1]), int(v[0])): k for k, v in fields.items() if v.size == 2 and v[1] > 0
        }
        found: dict[str, list[np.ndarray]] = {}
        for block, tag in zip(mesh.cells, tags, strict=True):
            dim = next((d for t, d in _GROUP_DIMS.items() if block.type.startswith(t)), None)
            if dim is None:
                continue
            data, tag = np.asarray(block.data), np.asarray(tag).reshape(-1)
            for t in np.unique(tag):
                name = groups.get((dim, int(t)))
                if name is not None:
                    found.setdefault(name, []).append(data[tag == t].reshape(-1))
        out = {k: np.unique(np.concatenate(v)).astype(np.int64) for k, v in found.items()}
        if out:
            return out
    sets = mesh.point_sets or {}
    return {
        str(k): np.unique(np.asarray(v, dtype=np.int64)) for k, v in sets.items() if len(v)
    }


def _meshio_read(name: str, data: bytes, ext: str) -> meshio.Mesh:
    """``meshio.read`` of ``data`` (a BOM removed: from a temporary copy), one-line errors.

    meshio prints its readers' errors and then calls ``sys.exit(1)`` when a file of a known
    extension cannot be parsed: what it prints is captured and the exit turned into an error.
    """
    chatter = io.StringIO()
    tmp = None
    try:
        source = name
        with open(name, "rb") as f:
            bom = f.read(3) == _BOM
        if bom:
            fd, tmp = tempfile.mkstemp(suffix=ext)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            source = tmp
        with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
            return meshio.read(source)
    except (Exception, SystemExit) as exc:  # one clear line is what users need
        said = " ".join(chatter.getvalue().split())
        detail = said if isinstance(exc, SystemExit) and said else f"{type(exc).__name__}: {exc}"
        detail = " ".join(
            detail.replace(f"file {name}", "it").replace(name, "it").split()
        ).removeprefix("Error: ")
        if len(detail) > 160:
            detail = detail[:157] + "..."
        what = "unknown file format" if "file format" in detail.lower() else "truncated or corrupt"
        raise MeshError(f"{name}: cannot read mesh ({what}: {detail})") from None
    finally:
        if tmp is not None:
            os.unlink(tmp)


def _checked(mesh: meshio.Mesh, name: str, linear: bool, volume_rtol: float) -> meshio.Mesh:
    """The used cell blocks of ``mesh``, corners taken, reoriented, checked."""
    points = np.asarray(mesh.points)
    if points.ndim != 2 or points.shape[1] not in (2, 3) or points.shape[0] == 0:
        raise MeshError(f"{name}: empty mesh (no points, or points of shape {points.shape})")
    if not np.issubdtype(points.dtype, np.number):
        raise MeshError(f"{name}: point coordinates are not numbers")
    points = points.astype(np.float64)
    if points.shape[1] == 2:
        points = np.column_stack([points, np.zeros(points.shape[0])])
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad.size:
        raise MeshError(
            f"{name}: point {bad[0]} has a non-finite coordinate {points[bad[0]].tolist()} "
            f"({bad.size} such points)"
        )
    blocks: dict[str, list[np.ndarray]] = {}
    for c in mesh.cells:
        data = np.asarray(c.data)
        if data.size == 0 or c.type in _ANNOTATIONS:
            continue
        kind = c.type
        if kind in _CORNERS and (kind.startswith("tetra") or linear):
            kind, k = _CORNERS[c.type]
            _log("%s: %d %s cells taken by their corner vertices", name, len(data), c.type)
            data = data[:, :k]
        blocks.setdefault(kind, []).append(data.astype(np.int64))
    if not blocks:
        found = sorted({c.type for c in mesh.cells if len(c.data)})
        raise MeshError(
            f"{name}: empty mesh (no triangles or tetrahedra; cells: {', '.join(found) or 'none'})"
        )
    n = points.shape[0]
    cells = []
    for kind, parts in blocks.items():
        data = np.concatenate(parts)
        out = np.flatnonzero((data < 0).any(axis=1) | (data >= n).any(axis=1))
        if out.size:
            raise MeshError(
                f"{name}: {kind} cell {out[0]} (vertices {data[out[0]].tolist()}) refers to a "
                f"point outside 0..{n - 1} ({out.size} such cells)"
            )
        if kind == "tetra":
            data = oriented_tetrahedra(points, data, name, volume_rtol)
        cells.append(meshio.CellBlock(kind, data))
    return meshio.Mesh(points, cells, point_sets=mesh_parts(mesh))


def oriented_tetrahedra(
    points: np.ndarray, tets: np.ndarray, name: str, volume_rtol: float
) -> np.ndarray:
    """``tets`` with the negatively oriented ones' last two vertices swapped (logged): a
    tet's vertex order is not its geometry.

    Args:
        points: ``(N, 3)`` coordinates.
        tets: ``(C, 4)`` vertex indices (in range).
        name: File or mesh name for the messages.
        volume_rtol: A tetrahedron with ``|V|`` at most this times its longest edge cubed
            is degenerate.

    Raises:
        MeshError: Naming ``name`` and the first degenerate tetrahedron.
    """
    vol = tet_volumes(points, tets)
    p = points[tets]
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    edge = np.sqrt(
        np.stack([((p[:, i] - p[:, j]) ** 2).sum(1) for i, j in pairs], axis=1).max(axis=1)
    )
    bad = np.flatnonzero(~(np.abs(vol) > volume_rtol * edge**3))
    if bad.size:
        t = bad[0]
        raise MeshError(
            f"{name}: tetrahedron {t} (vertices {tets[t].tolist()}) has zero volume "
            f"({vol[t]:.3e}; {bad.size} degenerate tetrahedra)"
        )
    neg = vol < 0
    if neg.any():
        _log("%s: %d negatively oriented tetrahedra reoriented", name, int(neg.sum()))
        tets = tets.copy()
        tets[neg] = tets[neg][:, [0, 1, 3, 2]]
    return tets


# ---------------------------------------------------------------------------------------
# STL
# ---------------------------------------------------------------------------------------
def _is_binary_stl(data: bytes) -> bool:
    """A binary STL by its size ``84 + 50 n`` (its 80-byte header may start with "solid")."""
    if len(data) < 84:
        return False
    n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    if len(data) != 84 + 50 * n:
        return False
    return not (_is_text(data) and b"endsolid" in data[-256:])  # an ASCII STL of that size


def _is_text(data: bytes) -> bool:
    """Whether ``data`` is (ASCII/UTF-8) text without NUL bytes."""
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return b"\0" not in data


def _read_binary_stl(data: bytes, name: str) -> meshio.Mesh:
    """Triangles of a binary STL (every corner its own point; merged by the surface)."""
    n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    if n == 0:
        raise MeshError(f"{name}: binary STL with no triangles")
    rec = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    tri = np.frombuffer(data, dtype=rec, count=n, offset=84)
    points = tri["v"].reshape(-1, 3).astype(np.float64)
    return meshio.Mesh(points, [("triangle", np.arange(3 * n, dtype=np.int64).reshape(n, 3))])


# ---------------------------------------------------------------------------------------
# legacy VTK POLYDATA
# ---------------------------------------------------------------------------------------
def _is_polydata(data: bytes) -> bool:
    head = data[:1024].upper()
    return head.lstrip().startswith(b"# VTK") and b"DATASET POLYDATA" in head


class _Cursor:
    """Sequential reader of a legacy VTK file: keyword lines, then ASCII tokens or
    big-endian binary arrays."""

    def __init__(self, data: bytes, name: str):
        self.data = data
        self.name = name
        self.pos = 0
        self.binary = False

    def line(self) -> str | None:
        """The next nonempty line (``None`` at the end)."""
        while self.pos < len(self.data):
            end = self.data.find(b"\n", self.pos)
            end = len(self.data) if end < 0 else end
            text = self.data[self.pos : end].decode("latin-1").strip()
            self.pos = end + 1
            if text:
                return text
        return None

    def array(self, count: int, vtk_type: str) -> np.ndarray:
        """``count`` values of ``vtk_type``."""
        dtype = _VTK_TYPES.get(vtk_type.lower())
        if dtype is None:
            raise MeshError(f"{self.name}: unknown VTK data type {vtk_type!r}")
        if self.binary:
            size = count * np.dtype(dtype).itemsize
            if self.pos + size > len(self.data):
                raise MeshError(f"{self.name}: truncated binary VTK data ({count} {vtk_type})")
            out = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.pos)
            self.pos += size
            return out.astype(np.float64 if dtype[1] == "f" else np.int64)
        values: list[bytes] = []
        while len(values) < count:
            end = self.data.find(b"\n", self.pos)
            end = len(self.data) if end < 0 else end
            if self.pos >= len(self.data):
                raise MeshError(
                    f"{self.name}: truncated VTK data ({len(values)} of {count} values)"
                )
            values.extend(self.data[self.pos : end].split())
            self.pos = end + 1
        if len(values) != count:
            raise MeshError(f"{self.name}: {len(values)} values where {count} were expected")
        kind = np.float64 if dtype[1] == "f" else np.int64
        try:
            return np.array([kind(v) for v in values], dtype=kind)
        except ValueError as exc:
            raise MeshError(f"{self.name}: bad VTK value ({exc})") from None


def _ints(words: list[str], name: str, line: str) -> list[int]:
    try:
        return [int(w) for w in words]
    except ValueError:
        raise MeshError(f"{name}: bad VTK line {line!r}") from None


def read_vtk_polydata(data: bytes, name: str) -> meshio.Mesh:
    """Points and triangles of a legacy VTK POLYDATA file (ASCII or BINARY; versions up to
    5.1, whose cells are OFFSETS + CONNECTIVITY arrays).

    POLYGONS are fan-triangulated, TRIANGLE_STRIPS split into triangles; polygons that all
    have four vertices, most of them not coplanar, are tetrahedra (LaPy writes its tet meshes
    so); VERTICES, LINES and point or cell data are skipped.

    Args:
        data: The file's bytes.
        name: The file, in messages.

    Raises:
        MeshError: A malformed or truncated file.
    """
    cur = _Cursor(data, name)
    cur.line()  # "# vtk DataFile Version x.y"
    cur.line()  # title
    fmt = (cur.line() or "").upper()
    if fmt not in ("ASCII", "BINARY"):
        raise MeshError(f"{name}: legacy VTK file neither ASCII nor BINARY ({fmt!r})")
    cur.binary = fmt == "BINARY"
    points = None
    tris: list[np.ndarray] = []
    tets: list[np.ndarray] = []
    while (line := cur.line()) is not None:
        words = line.split()
        key = words[0].upper()
        if key == "DATASET":
            continue
        if key in ("POINT_DATA", "CELL_DATA", "FIELD", "METADATA"):
            break
        if key == "POINTS":
            if len(words) != 3:
                raise MeshError(f"{name}: bad VTK line {line!r}")
            n = _ints(words[1:2], name, line)[0]
            points = cur.array(3 * n, words[2]).reshape(n, 3)
        elif key in ("POLYGONS", "TRIANGLE_STRIPS", "VERTICES", "LINES"):
            if len(words) != 3:
                raise MeshError(f"{name}: bad VTK line {line!r}")
            a, b = _ints(words[1:3], name, line)
            cells = _cell_lists(cur, a, b, name)
            if key == "POLYGONS" and points is not None and _are_tets(points, cells):
                _log("%s: 4-vertex POLYGONS read as tetrahedra (LaPy's convention)", name)
                tets.append(np.array(cells, dtype=np.int64).reshape(-1, 4))
            elif key == "POLYGONS":
                tris.extend(_fans(cells))
            elif key == "TRIANGLE_STRIPS":
                tris.extend(_strips(cells))
        else:
            raise MeshError(f"{name}: unexpected VTK section {words[0]!r}")
    if points is None:
        raise MeshError(f"{name}: no POINTS in the VTK file")
    blocks = [("triangle", np.concatenate(tris))] if tris else []
    if tets:
        blocks.append(("tetra", np.concatenate(tets)))
    return meshio.Mesh(points, blocks)


def _are_tets(points: np.ndarray, cells: list[np.ndarray]) -> bool:
    """Whether 4-vertex polygons are tetrahedra (LaPy writes tet meshes so): all cells have
    four vertices, most of them not coplanar."""
    if not cells or any(c.size != 4 for c in cells):
        return False
    t = np.array(cells, dtype=np.int64)
    if t.min() < 0 or t.max() >= len(points):
        return False
    p = points[t]
    edge = np.linalg.norm(p[:, 1:] - p[:, :1], axis=2).max(axis=1)
    solid = np.abs(tet_volumes(points, t)) > 1e-6 * edge**3
    return bool(solid.mean() > 0.5)


def _cell_lists(cur: _Cursor, a: int, b: int, name: str) -> list[np.ndarray]:
    """The vertex lists of a cell section: legacy (``a`` cells, ``b`` integers
    ``k i0 .. ik-1``) or 5.1 (``a`` offsets, ``b`` connectivity entries)."""
    save = cur.pos
    nxt = cur.line()
    if nxt is not None and nxt.split()[0].upper() == "OFFSETS":
        offsets = cur.array(a, nxt.split()[1])
        conn_line = cur.line() or ""
        if not conn_line.upper().startswith("CONNECTIVITY"):
            raise MeshError(f"{name}: OFFSETS without CONNECTIVITY in the VTK file")
        conn = cur.array(b, conn_line.split()[1])
        return [conn[offsets[i] : offsets[i + 1]] for i in range(a - 1)]
    cur.pos = save
    flat = cur.array(b, "int")
    out, i = [], 0
    for _ in range(a):
        if i >= flat.size:
            raise MeshError(f"{name}: VTK cell list shorter than its {a} cells")
        k = int(flat[i])
        out.append(flat[i + 1 : i + 1 + k])
        i += 1 + k
    if i != flat.size:
        raise MeshError(f"{name}: VTK cell list size {b} does not match its {a} cells")
    return out


def _fans(cells: list[np.ndarray]) -> list[np.ndarray]:
    out = []
    for c in cells:
        if c.size >= 3:
            k = np.arange(1, c.size - 1)
            out.append(np.column_stack([np.full(k.size, c[0]), c[k], c[k + 1]]))
    return out


def _strips(cells: list[np.ndarray]) -> list[np.ndarray]:
    out = []
    for c in cells:
        if c.size >= 3:
            k = np.arange(c.size - 2)
            t = np.column_stack([c[k], c[k + 1], c[k + 2]])
            t[1::2] = t[1::2][:, [1, 0, 2]]  # every other triangle flipped: one orientation
            out.append(t)
    return out
