"""A small VRML97 (.wrl) reader for textured ``IndexedFaceSet`` meshes (trimesh has none).

What it reads: every ``Shape`` whose geometry is an ``IndexedFaceSet``, anywhere under grouping
nodes (Group, Transform, Anchor, Billboard, Collision; the first LOD level; the chosen Switch
child), with its ``Coordinate``, ``coordIndex``, optional ``TextureCoordinate`` /
``texCoordIndex`` and the url of its ``ImageTexture``. Several Shapes are concatenated in file
order. A ``Coordinate`` or ``TextureCoordinate`` shared with ``DEF``/``USE`` is stored once, so
Shapes sharing a vertex list share vertex indices. Gzip-compressed files are accepted.

What it does not do: Transform fields are ignored with a warning (the vertices are returned as
written, in the file's frame); PROTO/EXTERNPROTO definitions are skipped with a warning; Inline,
primitives (Box, Sphere, ...), line and point sets are skipped with a warning; normals and
colours are not read.

Polygons are triangulated as fans from their first corner, (p0, pk, pk+1): right for convex
polygons (VRML's default ``convex TRUE``); a non-convex polygon may get folded triangles (a
warning says when a set declares ``convex FALSE``). Polygons with fewer than 3 corners are
dropped with a warning. ``ccw FALSE`` sets are flipped so all faces are counter-clockwise.

Bounded work: nodes nest at most :data:`~frontex_sfm.limits.MAX_WRL_DEPTH` levels deep; a node
reached again through ``USE`` is walked once (its face sets are read once anyway), so a chain of
``DEF Li Group { children [ USE Li-1 USE Li-1 ] }`` costs its length, not 2^length; the text
(after gunzip) is at most :data:`~frontex_sfm.limits.MAX_WRL_BYTES` and the triangles at most
:data:`~frontex_sfm.limits.MAX_MESH_FACES`. Warnings about skipped elements are one line per
kind, with a count and the first line.

Speed: the structure is tokenised with a regular expression, but the big bracketed arrays
(point, coordIndex, ...) are cut out with ``str.find`` and parsed by numpy in one call, so a
million-face file reads in a few seconds.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..limits import MAX_MESH_FACES, MAX_WRL_BYTES, MAX_WRL_DEPTH, mib
from ..progress import log

# Fields whose values are plain numbers, parsed in bulk; ints are MFInt32 (strict: no "1.0").
_INT_ARRAYS = frozenset({"coordIndex", "texCoordIndex", "normalIndex", "colorIndex"})
_FLOAT_ARRAYS = frozenset({"point", "vector", "color", "key", "keyValue", "height", "crossSection",
                           "spine", "scale", "orientation"})
_GROUPS = frozenset({"Group", "Transform", "Anchor", "Billboard", "Collision"})
_IDENTITY = {"translation": (0, 0, 0), "rotation": None, "scale": (1, 1, 1), "center": (0, 0, 0),
             "scaleOrientation": None}

_TOKEN = re.compile(r'(?:[\s,]+|#[^\n]*)*(?:("(?:[^"\\]|\\.)*")|([{}\[\]])|([^\s,{}\[\]"#]+))?', re.S)
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|0[xX][0-9a-fA-F]+")
_COMMENT = re.compile(r"#[^\n]*")
_ARRAY_WITH_COMMENTS = re.compile(r"(?:[^\]#]|#[^\n]*)*\]")
_BAD_TOKEN = re.compile(r"[^\s,]+")


@dataclass
class WrlMesh:
    """Triangles of the IndexedFaceSets of a VRML97 file, in the file's frame and units.

    Attributes:
        vertices: (V, 3) float64 Coordinate points of all Shapes, concatenated.
        faces: (F, 3) int64 triangles into ``vertices``, counter-clockwise.
        texcoords: (T, 2) float64 TextureCoordinate points in VRML's convention (origin at the
            lower left of the image, t up), or None when no Shape has texture coordinates.
        tex_faces: (F, 3) int64 into ``texcoords`` per triangle corner (-1 for faces of a Shape
            without texture coordinates), or None with ``texcoords``.
        texture_urls: per Shape, the first url of its ImageTexture as written (a relative URL,
            possibly %-encoded), or None.
        face_shape: (F,) int64 index of the Shape (into ``texture_urls``) of every face.
    """

    vertices: np.ndarray
    faces: np.ndarray
    texcoords: np.ndarray | None = None
    tex_faces: np.ndarray | None = None
    texture_urls: list[str | None] = field(default_factory=list)
    face_shape: np.ndarray | None = None


@dataclass
class _Node:
    type: str
    pos: int
    fields: dict = field(default_factory=dict)
    field_pos: dict = field(default_factory=dict)


@dataclass
class _Array:
    """A bulk-parsed numeric array and where its text starts (for error lines)."""

    values: np.ndarray
    pos: int


class _Parser:
    """Recursive-descent parser of the VRML97 node syntax, without a node schema."""

    def __init__(self, text: str, path: Path) -> None:
        self.text = text
        self.path = path
        self.pos = 0
        self.defs: dict[str, _Node | None] = {}
        self.depth = 0
        self.notes = _Notes(path, self)

    # -- errors and tokens ------------------------------------------------------------------
    def line(self, pos: int) -> int:
        return self.text.count("\n", 0, pos) + 1

    def fail(self, problem: str, pos: int, fix: str | None = None):
        raise InputFileError(self.path, problem, fix, line=self.line(pos))

    def next(self) -> tuple[str, str, int]:
        """The next token as (kind, text, start); kind is 'str', 'punct', 'word' or 'eof'."""
        m = _TOKEN.match(self.text, self.pos)
        start = m.start(1) if m.group(1) is not None else (m.start(2) if m.group(2) is not None else m.start(3))
        self.pos = m.end()
        if m.group(1) is not None:
            return "str", m.group(1), start
        if m.group(2) is not None:
            return "punct", m.group(2), start
        if m.group(3) is not None:
            return "word", m.group(3), start
        if self.pos < len(self.text):  # only an unterminated string stops the token pattern
            self.fail("unterminated string.", self.pos, 'Close it with ".')
        return "eof", "", self.pos

    def peek(self) -> tuple[str, str, int]:
        saved = self.pos
        tok = self.next()
        self.pos = saved
        return tok

    def expect(self, punct: str, what: str) -> int:
        kind, tok, start = self.next()
        if kind != "punct" or tok != punct:
            self.fail(f"expected '{punct}' {what}, found {tok or 'the end of the file'!r}.", start)
        return start

    # -- grammar ----------------------------------------------------------------------------
    def scene(self) -> list[_Node]:
        nodes = []
        while True:
            kind, tok, start = self.peek()
            if kind == "eof":
                return nodes
            if kind == "word" and self._statement(tok, start):
                continue
            node = self.node()
            if node is not None:
                nodes.append(node)

    def _statement(self, tok: str, start: int) -> bool:
        """Skip ROUTE and PROTO statements; True when one was consumed."""
        if tok == "ROUTE":
            for _ in range(4):  # ROUTE a.b TO c.d
                self.next()
            return True
        if tok in ("PROTO", "EXTERNPROTO"):
            self.next()
            kind, name, _ = self.next()
            self.notes.add(f"{tok} definition(s) skipped (their instances are read as unknown nodes)", start)
            self._skip_balanced("[", "]")
            if tok == "PROTO":
                self._skip_balanced("{", "}")
            else:
                self._value("url")
            return True
        return False

    def _skip_balanced(self, open_: str, close: str) -> None:
        start = self.expect(open_, "here")
        depth = 1
        while depth:
            kind, tok, pos = self.next()
            if kind == "eof":
                self.fail(f"'{open_}' is never closed.", start, f"Add the matching '{close}'.")
            if kind == "punct":
                depth += (tok == open_) - (tok == close)

    def node(self) -> _Node | None:
        self.depth += 1
        try:
            return self._node()
        finally:
            self.depth -= 1

    def _node(self) -> _Node | None:
        kind, tok, start = self.next()
        if self.depth > MAX_WRL_DEPTH:
            self.fail(f"nodes nest deeper than {MAX_WRL_DEPTH} levels (the limit); no real model needs that.",
                      start, "Flatten the scene graph (exporters write a few levels).")
        if kind != "word":
            self.fail(f"expected a node, found {tok or 'the end of the file'!r}.", start)
        if tok == "NULL":
            return None
        if tok == "USE":
            kind, name, pos = self.next()
            if name not in self.defs:
                self.fail(f"USE {name} names no earlier DEF.", pos, f"Define it first with DEF {name}.")
            return self.defs[name]
        if tok == "DEF":
            kind, name, pos = self.next()
            if kind != "word":
                self.fail("DEF must be followed by a name.", pos)
            node = self.node()
            self.defs[name] = node
            return node
        if not re.match(r"[A-Za-z_]", tok):
            self.fail(f"expected a node type, found {tok!r}.", start)
        node = _Node(tok, start)
        self.expect("{", f"after the node type {tok}")
        while True:
            kind, name, pos = self.next()
            if kind == "punct" and name == "}":
                return node
            if kind != "word":
                self.fail(f"expected a field name or '}}' in {tok}, found {name or 'the end of the file'!r}.",
                          pos, "Check for a missing '}' or a stray value.")
            self.pos = pos
            if self._statement(name, pos):
                continue
            self.next()
            node.fields[name] = self._value(name)
            node.field_pos[name] = pos

    def _is_node_start(self) -> bool:
        kind, tok, _ = self.peek()
        if kind != "word":
            return False
        if tok in ("DEF", "USE", "NULL"):
            return True
        saved = self.pos
        self.next()
        nxt = self.peek()
        self.pos = saved
        return nxt[0] == "punct" and nxt[1] == "{"

    def _value(self, name: str):
        kind, tok, start = self.peek()
        if kind == "punct" and tok == "[":
            if name in _INT_ARRAYS or name in _FLOAT_ARRAYS:
                array = self._numeric_array(name, start)
                if array is not None:
                    return array
            return self._list(start)
        if self._is_node_start():
            return self.node()
        if kind == "str":
            self.next()
            return _unquote(tok)
        if kind == "word":
            if tok in ("TRUE", "FALSE"):
                self.next()
                return tok == "TRUE"
            values = []
            while kind == "word" and _NUMBER.fullmatch(tok):
                self.next()
                values.append(_number(tok))
                kind, tok, _ = self.peek()
            if values:
                return values[0] if len(values) == 1 else tuple(values)
        self.fail(f"field {name} has no readable value (found {tok or 'the end of the file'!r}).", start)

    def _list(self, start: int) -> list:
        self.expect("[", "")
        items = []
        while True:
            kind, tok, pos = self.peek()
            if kind == "punct" and tok == "]":
                self.next()
                return items
            if kind == "eof":
                self.fail("'[' is never closed.", start, "Add the matching ']'.")
            if kind == "str":
                self.next()
                items.append(_unquote(tok))
            elif self._is_node_start():
                items.append(self.node())
            elif kind == "word" and tok in ("TRUE", "FALSE"):
                self.next()
                items.append(tok == "TRUE")
            elif kind == "word" and _NUMBER.fullmatch(tok):
                self.next()
                items.append(_number(tok))
            else:
                self.fail(f"unexpected {tok!r} in a list.", pos)

    def _numeric_array(self, name: str, start: int) -> _Array | None:
        """Parse ``[ numbers ]`` at ``start`` in one numpy call; None if it holds nodes or strings."""
        body = start + 1
        end = self.text.find("]", body)
        if end < 0:
            self.fail(f"the '[' of {name} is never closed.", start, "Add the matching ']'.")
        segment = self.text[body:end]
        if "#" in segment:  # a comment may hide a ']': find the real end, then drop the comments
            m = _ARRAY_WITH_COMMENTS.match(self.text, body)
            if m is None:
                self.fail(f"the '[' of {name} is never closed.", start, "Add the matching ']'.")
            end = m.end() - 1
            segment = _COMMENT.sub("", self.text[body:end])
        if "{" in segment or '"' in segment:
            return None
        dtype = np.int64 if name in _INT_ARRAYS else np.float64
        flat = segment.replace(",", " ")
        if not flat.strip():
            values = np.zeros(0, dtype=dtype)
        else:
            try:
                values = np.fromstring(flat, dtype=dtype, sep=" ")
            except ValueError:
                self._bad_number(name, segment, body, dtype)
        self.pos = end + 1
        if dtype == np.float64 and not np.isfinite(values).all():
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            self.fail(f"{name} holds a non-finite number.", self._token_pos(segment, body, bad))
        return _Array(values, body)

    def _token_pos(self, segment: str, body: int, k: int) -> int:
        """File position of the k-th number of an array whose text (comments removed) starts at body.

        Comments removal keeps newlines, so line numbers stay right even when columns do not.
        """
        for i, m in enumerate(_BAD_TOKEN.finditer(segment)):
            if i == k:
                return _line_offset(self.text, body, segment, m.start())
        return body

    def _bad_number(self, name: str, segment: str, body: int, dtype) -> None:
        kind = "an integer" if dtype == np.int64 else "a number"
        for m in _BAD_TOKEN.finditer(segment):
            tok = m.group()
            ok = re.fullmatch(r"[+-]?\d+", tok) if dtype == np.int64 else _NUMBER.fullmatch(tok)
            if not ok:
                self.fail(f"{name} holds {tok!r}, which is not {kind}.",
                          _line_offset(self.text, body, segment, m.start()),
                          "Fix or remove that value.")
        self.fail(f"{name} could not be read as numbers.", body)


def _line_offset(text: str, body: int, segment: str, offset: int) -> int:
    """Map an offset in the (comment-stripped) text of an array starting at file offset ``body``
    to a file offset on the same line (comment removal keeps the newlines)."""
    line_in_segment = segment.count("\n", 0, offset)
    pos = body
    for _ in range(line_in_segment):
        pos = text.index("\n", pos) + 1
    return pos


def _unquote(token: str) -> str:
    return re.sub(r"\\(.)", r"\1", token[1:-1], flags=re.S)


def _number(tok: str) -> float:
    return float(int(tok, 16)) if tok[:2] in ("0x", "0X") else float(tok)


# -- geometry -------------------------------------------------------------------------------

def _fan(index: np.ndarray, parser: _Parser, node: _Node, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a -1-separated index list into polygons; returns (starts, lengths, index)."""
    if index.size and (index < -1).any():
        bad = int(np.flatnonzero(index < -1)[0])
        parser.fail(f"{name} holds the index {int(index[bad])}; indices are >= 0 and -1 ends a polygon.",
                    node.field_pos[name])
    ends = np.flatnonzero(index == -1)
    if index.size and index[-1] != -1:  # the last polygon may omit its -1
        ends = np.append(ends, index.size)
    starts = np.concatenate([[0], ends[:-1] + 1]).astype(np.int64) if ends.size else np.zeros(0, np.int64)
    return starts, ends - starts, index


def _triangulate(starts: np.ndarray, lengths: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Fan triangles (p0, pk, pk+1) of every polygon with >= 3 corners, in polygon order: (T, 3)."""
    ntri = np.maximum(lengths - 2, 0)
    total = int(ntri.sum())
    poly = np.repeat(np.arange(len(starts)), ntri)
    k = np.arange(total) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = starts[poly]
    return np.stack([index[s], index[s + k + 1], index[s + k + 2]], axis=1).astype(np.int64)


def _field(node: _Node | None, name: str, default=None):
    return default if node is None else node.fields.get(name, default)


def _texture_url(shape: _Node) -> str | None:
    texture = _field(_field(shape, "appearance"), "texture")
    if texture is None or texture.type != "ImageTexture":
        return None
    url = texture.fields.get("url")
    if isinstance(url, str):
        return url
    if isinstance(url, list) and url and isinstance(url[0], str):
        return url[0]
    return None


class _Collector:
    """Walks the scene graph and concatenates the IndexedFaceSets of its Shapes."""

    def __init__(self, parser: _Parser) -> None:
        self.parser = parser
        self.vertex_blocks: list[np.ndarray] = []
        self.uv_blocks: list[np.ndarray] = []
        self.n_vertices = 0
        self.n_uvs = 0
        self.coord_offset: dict[int, int] = {}
        self.uv_offset: dict[int, int] = {}
        self.faces: list[np.ndarray] = []
        self.tex_faces: list[np.ndarray | None] = []
        self.urls: list[str | None] = []
        self.seen: set[int] = set()
        self.transform_warned = False
        self.n_faces = 0

    def walk(self, root) -> None:
        """Visit the scene graph in file order; a node reached again (USE) is not walked again."""
        stack = [root]
        walked: set[int] = set()
        while stack:
            node = stack.pop()
            if isinstance(node, list):
                stack.extend(reversed(node))
                continue
            if not isinstance(node, _Node):
                continue
            if id(node) in walked:
                if node.type == "Shape" or "children" in node.fields or node.type in ("LOD", "Switch"):
                    self.parser.notes.add("reused (USE) node(s) read once", node.pos)
                continue
            walked.add(id(node))
            if node.type == "Shape":
                self.shape(node)
            elif node.type in _GROUPS or (node.type not in ("LOD", "Switch") and "children" in node.fields):
                if node.type == "Transform":
                    self._warn_transform(node)
                stack.append(node.fields.get("children", []))
            elif node.type == "LOD":
                levels = node.fields.get("level", [])
                stack.append(levels[:1] if isinstance(levels, list) else levels)
            elif node.type == "Switch":
                choice = node.fields.get("choice", [])
                which = node.fields.get("whichChoice", -1)
                choices = choice if isinstance(choice, list) else [choice]
                if isinstance(which, float) and 0 <= which < len(choices):
                    stack.append(choices[int(which)])
            elif node.type == "Inline":
                self.parser.notes.add("Inline node(s) not followed; their geometry is not read", node.pos)

    def _warn_transform(self, node: _Node) -> None:
        for name, identity in _IDENTITY.items():
            if name not in node.fields:
                continue
            value = node.fields[name]
            is_identity = (value == identity) if identity is not None else (
                isinstance(value, tuple) and len(value) == 4 and value[3] == 0)
            if not is_identity and not self.transform_warned:
                log.warning("%s, line %d: Transform fields are ignored; vertices are read in the "
                            "coordinates written in the file.", self.parser.path, self.parser.line(node.pos))
                self.transform_warned = True

    def shape(self, shape: _Node) -> None:
        geometry = shape.fields.get("geometry")
        if geometry is None:
            return
        if not isinstance(geometry, _Node):
            return
        if geometry.type != "IndexedFaceSet":
            self.parser.notes.add(f"{geometry.type} geometry skipped (only IndexedFaceSet is read)", geometry.pos)
            return
        if id(geometry) in self.seen:  # a USEd face set would only duplicate its faces
            self.parser.notes.add("reused (USE) node(s) read once", geometry.pos)
            return
        self.seen.add(id(geometry))
        self.face_set(geometry, _texture_url(shape))

    def _points(self, node, owner: _Node, field_name: str, width: int, what: str) -> np.ndarray:
        p = self.parser
        if node is None:
            p.fail(f"IndexedFaceSet has no {field_name}.", owner.pos, f"Add a {field_name} {what} {{ point [...] }}.")
        if node.type != what:
            p.fail(f"{field_name} must be a {what}, found {node.type}.", node.pos)
        point = node.fields.get("point")
        if not isinstance(point, _Array):
            if point is None or point == []:
                return np.zeros((0, width))
            p.fail(f"{what} point must be a list of numbers.", node.pos)
        if point.values.size % width:
            p.fail(f"{what} point holds {point.values.size} numbers, not a multiple of {width}.", point.pos)
        return point.values.reshape(-1, width)

    def _index(self, node: _Node, name: str) -> np.ndarray:
        value = node.fields.get(name)
        if value is None or value == []:
            return np.zeros(0, np.int64)
        if not isinstance(value, _Array):
            self.parser.fail(f"{name} must be a list of integers.", node.field_pos[name])
        return value.values

    def face_set(self, ifs: _Node, url: str | None) -> None:
        p = self.parser
        coord = ifs.fields.get("coord")
        points = self._points(coord, ifs, "coord", 3, "Coordinate")
        if id(coord) not in self.coord_offset:
            self.coord_offset[id(coord)] = self.n_vertices
            self.vertex_blocks.append(points)
            self.n_vertices += len(points)
        v_off = self.coord_offset[id(coord)]

        starts, lengths, index = _fan(self._index(ifs, "coordIndex"), p, ifs, "coordIndex")
        if index.size and index.max() >= len(points):
            bad = int(np.flatnonzero(index >= len(points))[0])
            p.fail(f"coordIndex holds {int(index[bad])} but the Coordinate has {len(points)} points "
                   f"(indices 0 to {len(points) - 1}).", self._array_pos(ifs, "coordIndex", bad))
        short = int((lengths < 3).sum())
        if short:
            p.notes.add("polygon(s) with fewer than 3 corners dropped", ifs.field_pos.get("coordIndex", ifs.pos),
                        short)
        if ifs.fields.get("convex", True) is False:
            p.notes.add("face set(s) with convex FALSE: their polygons are still split as fans, which "
                        "assumes convex polygons", ifs.pos)
        self.n_faces += int(np.maximum(lengths - 2, 0).sum())
        if self.n_faces > MAX_MESH_FACES:
            p.fail(f"holds more than {MAX_MESH_FACES} triangles (the limit).", ifs.pos,
                   "Simplify the mesh or split it into parts.")
        faces = _triangulate(starts, lengths, index)

        tex_faces = None
        tex_coord = ifs.fields.get("texCoord")
        if tex_coord is not None:
            uvs = self._points(tex_coord, ifs, "texCoord", 2, "TextureCoordinate")
            if id(tex_coord) not in self.uv_offset:
                self.uv_offset[id(tex_coord)] = self.n_uvs
                self.uv_blocks.append(uvs)
                self.n_uvs += len(uvs)
            t_index = self._index(ifs, "texCoordIndex")
            name = "texCoordIndex"
            if t_index.size == 0:  # VRML97: an empty texCoordIndex means "use coordIndex"
                t_index, name = index, "coordIndex"
            t_starts, t_lengths, t_index = _fan(t_index, p, ifs, name)
            if not (np.array_equal(t_starts, starts) and np.array_equal(t_lengths, lengths)):
                p.fail("texCoordIndex does not have the same polygons (the same -1 positions) as coordIndex.",
                       ifs.field_pos.get("texCoordIndex", ifs.pos), "Give one texture index per polygon corner.")
            if t_index.size and t_index.max() >= len(uvs):
                bad = int(np.flatnonzero(t_index >= len(uvs))[0])
                p.fail(f"{name} holds {int(t_index[bad])} but the TextureCoordinate has {len(uvs)} points.",
                       self._array_pos(ifs, name, bad))
            tex_faces = _triangulate(t_starts, t_lengths, t_index) + self.uv_offset[id(tex_coord)]

        if ifs.fields.get("ccw", True) is False:  # make every face counter-clockwise
            faces = faces[:, [0, 2, 1]]
            tex_faces = None if tex_faces is None else tex_faces[:, [0, 2, 1]]
        self.faces.append(faces + v_off)
        self.tex_faces.append(tex_faces)
        self.urls.append(url)

    def _array_pos(self, node: _Node, name: str, k: int) -> int:
        array = node.fields.get(name)
        if not isinstance(array, _Array):
            return node.field_pos.get(name, node.pos)
        end = self.parser.text.find("]", array.pos)
        segment = _COMMENT.sub("", self.parser.text[array.pos:end])
        for i, m in enumerate(_BAD_TOKEN.finditer(segment)):
            if i == k:
                return _line_offset(self.parser.text, array.pos, segment, m.start())
        return array.pos

    def result(self) -> WrlMesh:
        n_faces = [len(f) for f in self.faces]
        faces = np.concatenate(self.faces) if self.faces else np.zeros((0, 3), np.int64)
        vertices = np.concatenate(self.vertex_blocks) if self.vertex_blocks else np.zeros((0, 3))
        texcoords = tex_faces = None
        if any(t is not None for t in self.tex_faces):
            texcoords = np.concatenate(self.uv_blocks)
            tex_faces = np.concatenate([t if t is not None else np.full((n, 3), -1, np.int64)
                                        for t, n in zip(self.tex_faces, n_faces)])
        face_shape = np.repeat(np.arange(len(n_faces), dtype=np.int64), n_faces)
        return WrlMesh(vertices.astype(np.float64), faces.astype(np.int64), texcoords, tex_faces,
                       list(self.urls), face_shape)


class _Notes:
    """Warnings about what is skipped, one line per kind with a count and the first line (a file
    with a million skipped elements gives one line, not a million)."""

    def __init__(self, path: Path, parser: "_Parser") -> None:
        self.path, self.parser = path, parser
        self.kinds: dict[str, list[int]] = {}  # message -> [count, first position]

    def add(self, message: str, pos: int, count: int = 1) -> None:
        entry = self.kinds.setdefault(message, [0, pos])
        entry[0] += count

    def emit(self) -> None:
        for message, (count, pos) in self.kinds.items():
            log.warning("%s: %d %s (first on line %d).", self.path, count, message, self.parser.line(pos))


def _gunzip(path: Path, raw: bytes) -> bytes:
    """Decompress a .wrl.gz, refusing more than MAX_WRL_BYTES of text (a gzip bomb)."""
    import zlib

    inflate = zlib.decompressobj(wbits=31)
    try:
        out = inflate.decompress(raw, MAX_WRL_BYTES + 1)
    except zlib.error as exc:
        raise InputFileError(path, f"is a damaged gzip file ({exc}).") from None
    if len(out) > MAX_WRL_BYTES:
        raise InputFileError(path, f"unpacks to more than the {mib(MAX_WRL_BYTES)} a VRML file may have "
                             "(the limit).", "Simplify the mesh or split it into parts.")
    return out


def read_wrl(path: str | Path) -> WrlMesh:
    """Read the triangles, texture coordinates and texture urls of a VRML97 file.

    Args:
        path: a ``.wrl`` file (plain or gzip-compressed), ``#VRML V2.0`` header.

    Returns:
        :class:`WrlMesh` (vertices in the file's frame and units; see the module docstring).

    Raises:
        InputFileError: missing or unreadable file, not VRML97, a syntax error or an index out
            of range (the message names the line), or no IndexedFaceSet faces at all.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(path, "does not exist.", "Check the path.") from None
    except OSError as exc:
        raise InputFileError(path, f"cannot be read ({exc.strerror}).") from None
    if raw[:2] == b"\x1f\x8b":
        raw = _gunzip(path, raw)
    elif len(raw) > MAX_WRL_BYTES:
        raise InputFileError(path, f"is {mib(len(raw))}, more than the {mib(MAX_WRL_BYTES)} a VRML file may have "
                             "(the limit).", "Simplify the mesh or split it into parts.")
    text = raw.decode("utf-8", errors="replace")
    if text.startswith("\ufeff"):
        text = text[1:]
    if text.startswith("#VRML V1.0"):
        raise InputFileError(path, "is VRML 1.0, which is not supported.", "Convert it to VRML97 (V2.0).", line=1)
    if not text.startswith("#VRML V2.0"):
        raise InputFileError(path, "is not a VRML97 file: it does not start with '#VRML V2.0 utf8'.",
                             "Give a VRML97 .wrl file.", line=1)
    parser = _Parser(text, path)
    collector = _Collector(parser)
    try:
        collector.walk(parser.scene())
    finally:
        parser.notes.emit()
    mesh = collector.result()
    if len(mesh.faces) == 0:
        raise InputFileError(path, "holds no IndexedFaceSet with faces.",
                             "Export the mesh as a VRML97 IndexedFaceSet.")
    return mesh
