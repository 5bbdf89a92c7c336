"""HBM SoMat eDAQ / eDAQXR SIE reader (both XML dialects: SIE 0.1 and SIE 1.0).

An SIE file is a stream of blocks ``size | group | sync 0x51EDA7A0 | payload | CRC-32 | size``
(big-endian u32). Group 0 holds XML metadata (all group-0 payloads concatenated; ``<sie>`` is
never closed), group 1 holds block indexes, every other group holds data that the XML's
*decoders* (tiny programs of ``read``/``loop``/``sample``/``seek``/``set``/``if``) turn into rows.

This reader

* checks every block (sync word, both size fields, CRC-32 unless it is 0 = "not computed");
* merges the XML the way the SIE spec says (``ch``/``dim``/``test`` merge by key, ``tag``/
  ``data``/``xform`` replace, ``base=`` inheritance, ``test=``/``ch=``/``dim=`` shortcuts), in
  both dialects (0.1: ``channel``/``dimension``/``transform``/``SIE:*``; 1.0: ``ch``/``dim``/
  ``xform``/``core:*``/``somat:*``);
* decodes time-history channels (``somat:sequential``, 0.1 ``timhis``) with ``np.frombuffer`` on
  the whole payload when the decoder has the common "start index, then loop of one numeric read
  + sample" shape, and with a general decoder interpreter otherwise;
* returns one :class:`~vibkit.recording.Channel` per time-history channel (stored dtype kept,
  scale/offset from the value dimension's transform), and lists every other channel
  (histograms, rainflow, time-at-level, message logs, bursts) in the recording's metadata under
  ``sie_other_channels`` with a warning.

See ``docs/formats-sie-rpc3.md`` for the mapping of tags onto Channel fields.
"""

from __future__ import annotations

import ast
import contextlib
import copy
import itertools
import math
import mmap
import operator
import struct
import warnings
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import units
from ..errors import FormatError
from ..recording import Channel, Recording

__all__ = ["FORMAT", "SYNC_WORD", "read", "sniff"]

FORMAT = "sie"
SYNC_WORD = 0x51EDA7A0
_SYNC = SYNC_WORD.to_bytes(4, "big")
_HEADER = struct.Struct(">III")
_TRAILER = struct.Struct(">II")
_MIN_BLOCK = 20

# 0.1 element names -> 1.0 element names
_ALIAS = {"channel": "ch", "dimension": "dim", "transform": "xform"}
# XML/index groups are described by these file-level tags; they are not metadata facts
_STRUCTURAL_TAGS = {"sie:xml_metadata", "SIE:XML_Definition", "sie:block_index", "SIE:BlockIndex"}
_UNIT_TAGS = ("core:units", "SIE:units", "units")
_TEXT_FORMATS = ("text/", "application/tce", "application/xml")


def sniff(head: bytes, path: Path) -> bool:
    """True when `head` starts with an SIE block (sync word 0x51EDA7A0 at offset 8)."""
    return len(head) >= 12 and head[8:12] == _SYNC


# ---------------------------------------------------------------------------------------------
# block layer
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Block:
    offset: int  # of the block in the file
    group: int
    start: int  # payload start
    end: int  # payload end (exclusive)


def _scan_blocks(buf: bytes, path: Path, *, verify_crc: bool) -> list[_Block]:
    """Every block of `buf`, checked (sync word, size == trailing size, CRC-32)."""
    with memoryview(buf) as view:
        return _scan(buf, view, len(buf), path, verify_crc=verify_crc, blocks=[])


def _scan(
    buf: bytes, view: memoryview, n: int, path: Path, *, verify_crc: bool, blocks: list[_Block]
) -> list[_Block]:
    off = 0
    while off < n:
        if n - off < _MIN_BLOCK:
            raise FormatError(
                f"{path}: truncated file: {n - off} bytes left at offset {off}, "
                f"less than one SIE block header+trailer ({_MIN_BLOCK} bytes)"
            )
        size, group, sync = _HEADER.unpack_from(buf, off)
        if sync != SYNC_WORD:
            raise FormatError(
                f"{path}: block at offset {off}: sync word is 0x{sync:08X}, "
                f"not 0x{SYNC_WORD:08X} (corrupt file or not SIE)"
            )
        if size < _MIN_BLOCK:
            raise FormatError(
                f"{path}: block at offset {off} (group {group}): size field {size} "
                f"is less than the {_MIN_BLOCK}-byte minimum"
            )
        if off + size > n:
            raise FormatError(
                f"{path}: block at offset {off} (group {group}): size field {size} "
                f"reaches beyond the end of the file ({n - off} bytes left; truncated?)"
            )
        crc, size2 = _TRAILER.unpack_from(buf, off + size - 8)
        if size2 != size:
            raise FormatError(
                f"{path}: block at offset {off} (group {group}): size field {size} "
                f"!= trailing size field {size2}"
            )
        if verify_crc and crc != 0:
            got = zlib.crc32(view[off : off + size - 8])
            if got != crc:
                raise FormatError(
                    f"{path}: CRC-32 mismatch in block at offset {off} (group {group}): "
                    f"stored 0x{crc:08X}, computed 0x{got:08X}"
                )
        blocks.append(_Block(off, group, off + 12, off + size - 8))
        off += size
    return blocks


@contextlib.contextmanager
def _mapped(path: Path) -> Iterator[bytes]:
    """The file's bytes, memory-mapped (read-only): no copy of the whole file on the heap."""
    try:
        fh = path.open("rb")
    except FileNotFoundError:
        raise FormatError(f"{path}: file not found") from None
    with fh:
        if path.stat().st_size == 0:
            raise FormatError(f"{path}: file is empty")
        mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        yield mm  # type: ignore[misc]
    finally:
        with contextlib.suppress(
            BufferError
        ):  # a view still alive (an exception's frame): GC closes it
            mm.close()


# ---------------------------------------------------------------------------------------------
# XML model with the SIE merge rules
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _GroupRef:
    """A tag whose value is the concatenated payload of a group."""

    group: int
    format: str


@dataclass(slots=True)
class _Dim:
    index: int
    group: str | None = None
    tags: dict[str, Any] = field(default_factory=dict)
    data: tuple[str, str] | None = None  # (decoder id, v index)
    xform: dict[str, str] | None = None


@dataclass(slots=True)
class _Chan:
    id: str
    name: str = ""
    group: str | None = None
    test: str | None = None
    tags: dict[str, Any] = field(default_factory=dict)
    dims: dict[int, _Dim] = field(default_factory=dict)

    def dim(self, index: int) -> _Dim:
        if index not in self.dims:
            self.dims[index] = _Dim(index)
        return self.dims[index]


@dataclass(slots=True)
class _Test:
    id: str
    tags: dict[str, Any] = field(default_factory=dict)


@dataclass(slots=True)
class _Model:
    path: Path
    version: str = ""
    tags: dict[str, Any] = field(default_factory=dict)
    tests: dict[str, _Test] = field(default_factory=dict)
    chans: dict[str, _Chan] = field(default_factory=dict)
    decoders: dict[str, ET.Element] = field(default_factory=dict)

    def test(self, tid: str) -> _Test:
        if tid not in self.tests:
            self.tests[tid] = _Test(tid)
        return self.tests[tid]

    def chan(self, cid: str, *, base: str | None = None) -> _Chan:
        if cid not in self.chans:
            if base is not None:
                if base not in self.chans:
                    raise FormatError(
                        f"{self.path}: XML channel id={cid!r} has base={base!r}, "
                        f"which is not defined before it"
                    )
                ch = copy.deepcopy(self.chans[base])
                ch.id = cid
                ch.test = None
            else:
                ch = _Chan(cid)
            self.chans[cid] = ch
        return self.chans[cid]


def _local(tag: str) -> str:
    name = tag.rsplit("}", 1)[-1]
    return _ALIAS.get(name, name)


def _dim_index(path: Path, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise FormatError(f"{path}: XML dim index={text!r} is not an integer") from None


def _visit(m: _Model, el: ET.Element, test: str | None, ch: str | None, dim: int | None) -> None:
    name = _local(el.tag) if isinstance(el.tag, str) else ""
    a = el.attrib
    # path shortcuts: test=, ch=, dim= on any element other than the one they name
    if name != "test" and "test" in a:
        test = a["test"]
    if name != "ch" and "ch" in a:
        ch, dim = a["ch"], None
    if name != "dim" and "dim" in a:
        dim = _dim_index(m.path, a["dim"])

    if name == "sie":
        m.version = a.get("version", m.version)
        for child in el:
            _visit(m, child, None, None, None)
    elif name == "decoder":
        m.decoders[a.get("id", "")] = el  # replace
    elif name == "test":
        tid = a.get("id", "")
        m.test(tid)
        for child in el:
            _visit(m, child, tid, None, None)
    elif name == "ch":
        c = m.chan(a.get("id", ""), base=a.get("base"))
        if "name" in a:
            c.name = a["name"]
        if "group" in a:
            c.group = a["group"]
        if test is not None:
            c.test = test
        for child in el:
            _visit(m, child, test, c.id, None)
    elif name == "dim":
        if ch is None:
            return  # a dim outside any channel has nothing to describe
        d = m.chan(ch).dim(_dim_index(m.path, a.get("index", "0")))
        if "group" in a:
            d.group = a["group"]
        for child in el:
            _visit(m, child, test, ch, d.index)
    elif name in ("tag", "units"):
        key = a.get("id", "") if name == "tag" else "units"
        if "group" in a and not (el.text or "").strip():
            try:
                value: Any = _GroupRef(int(a["group"]), a.get("format", ""))
            except ValueError:
                value = "".join(el.itertext())
        else:
            value = "".join(el.itertext())
        if ch is not None:
            c = m.chan(ch)
            if test is not None and c.test is None:
                c.test = test
            target = c.dim(dim).tags if dim is not None else c.tags
        elif test is not None:
            target = m.test(test).tags
        else:
            target = m.tags
        target[key] = value  # replace
    elif name == "data":
        if ch is not None and dim is not None:
            m.chan(ch).dim(dim).data = (a.get("decoder", ""), a.get("v", ""))
    elif name == "xform":
        if ch is not None and dim is not None:
            m.chan(ch).dim(dim).xform = dict(a)
    # any other element (comments, vendor extensions) carries nothing vibkit reads


# an SIE file nests test > channel > dimension > data > decoder loops a few levels deep; the
# visitor, the decoder compiler and the evaluator recurse, so deeper input is refused up front
_MAX_XML_DEPTH = 64
_MAX_EXPR_DEPTH = 32
_MAX_EXPR_CHARS = 1000
_MAX_SHIFT = 64


def _depth(root: ET.Element) -> int:
    """Nesting depth of an element tree, counted without recursion."""
    deepest, stack = 0, [(root, 1)]
    while stack:
        el, d = stack.pop()
        deepest = max(deepest, d)
        if d <= _MAX_XML_DEPTH:
            stack.extend((c, d + 1) for c in el)
    return deepest


def _parse_xml(xml: bytes, path: Path) -> _Model:
    text = xml.rstrip(b"\x00 \t\r\n")
    if not text.rstrip().endswith(b"</sie>"):
        text += b"\n</sie>"  # the <sie> element is never closed in a stream
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise FormatError(f"{path}: the XML metadata (group 0) does not parse: {exc}") from None
    depth = _depth(root)
    if depth > _MAX_XML_DEPTH:
        raise FormatError(f"{path}: the XML metadata (group 0) nests {depth} elements deep, more than "
                          f"the {_MAX_XML_DEPTH} an SIE file uses: damaged or hostile")
    if _local(root.tag) != "sie":
        raise FormatError(
            f"{path}: the XML metadata (group 0) has root <{_local(root.tag)}>, not <sie>"
        )
    m = _Model(path)
    _visit(m, root, None, None, None)
    return m


# ---------------------------------------------------------------------------------------------
# decoder language
# ---------------------------------------------------------------------------------------------
class _EndOfData(Exception):
    """A read needs more bytes than the payload has left: the decoder stops (as libsie does)."""


_BINOPS: dict[type, Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: lambda x, y: x / y if y else math.nan,
    ast.Mod: lambda x, y: math.fmod(x, y) if y else math.nan,
    ast.BitAnd: lambda x, y: _bits(x, y, operator.and_),
    ast.BitOr: lambda x, y: _bits(x, y, operator.or_),
    ast.LShift: lambda x, y: _bits(x, y, operator.lshift),
    ast.RShift: lambda x, y: _bits(x, y, operator.rshift),
}


def _bits(x: float, y: float, op: Callable[[int, int], int]) -> float:
    """A bitwise operator on two values as 64-bit integers; NaN for what is not one (inf, nan,
    |x| >= 2**64, a shift outside 0..64), never an OverflowError or a 10**9-bit integer."""
    if not (math.isfinite(x) and math.isfinite(y) and abs(x) < 2.0**64 and abs(y) < 2.0**64):
        return math.nan
    a, b = int(x), int(y)
    if op in (operator.lshift, operator.rshift) and not 0 <= b <= _MAX_SHIFT:
        return math.nan
    return float(op(a, b))
_CMPOPS: dict[type, Callable[[float, float], bool]] = {
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
}


class _Expr:
    """A decoder value: a number, a variable name, or an ``{expression}`` with ``$var``."""

    __slots__ = ("const", "node", "text")

    def __init__(self, text: str, where: str) -> None:
        self.text = text
        self.const: float | None = None
        self.node: ast.AST | None = None
        s = text.strip()
        if s.startswith("{") and s.endswith("}"):
            if len(s) > _MAX_EXPR_CHARS:
                raise FormatError(f"{where}: expression of {len(s)} characters is longer than {_MAX_EXPR_CHARS} "
                                  "(damaged or hostile)")
            if max(itertools.accumulate(1 if c == "(" else -1 if c == ")" else 0 for c in s)) > _MAX_EXPR_DEPTH:
                raise FormatError(f"{where}: expression {s[:60]!r}... nests parentheses deeper than {_MAX_EXPR_DEPTH}")
            src = s[1:-1].replace("&&", " and ").replace("||", " or ")
            src = src.replace("!=", "\0").replace("!", " not ").replace("\0", "!=")
            src = src.replace("$", "V_")
            try:
                self.node = ast.parse(src.strip(), mode="eval").body
            except (SyntaxError, ValueError, MemoryError, RecursionError):  # ValueError: a 5000-digit integer
                raise FormatError(f"{where}: expression {text[:80]!r} does not parse") from None
            self._check(self.node, where)
            if _expr_depth(self.node) > _MAX_EXPR_DEPTH:
                raise FormatError(f"{where}: expression {text[:60]!r}... nests deeper than {_MAX_EXPR_DEPTH} "
                                  "operations (damaged or hostile)")
        else:
            num = _number(s)
            if num is None:
                self.node = ast.Name(id="V_" + s)
            else:
                self.const = num

    def _check(self, node: ast.AST, where: str) -> None:
        ok = (
            ast.Expression,
            ast.BinOp,
            ast.UnaryOp,
            ast.Compare,
            ast.BoolOp,
            ast.Constant,
            ast.Name,
            ast.Load,
            ast.USub,
            ast.UAdd,
            ast.Not,
            ast.And,
            ast.Or,
            *_BINOPS,
            *_CMPOPS,
        )
        for sub in ast.walk(node):
            if (
                not isinstance(sub, ok)
                or (isinstance(sub, ast.Name) and not sub.id.startswith("V_"))
                or (isinstance(sub, ast.Constant) and not isinstance(sub.value, int | float))
                or (isinstance(sub, ast.Constant) and isinstance(sub.value, int) and abs(sub.value) >= 2**64)
            ):
                raise FormatError(
                    f"{where}: expression {self.text!r} uses something other than "
                    f"numbers, $variables and arithmetic/comparison operators"
                )

    def __call__(self, env: dict[str, Any]) -> float:
        if self.const is not None:
            return self.const
        return _eval(self.node, env)  # type: ignore[arg-type]


def _expr_depth(node: ast.AST) -> int:
    """Depth of an expression tree, counted without recursion (``1+1+...+1`` is as deep as it is long)."""
    deepest, stack = 0, [(node, 1)]
    while stack:
        n, d = stack.pop()
        deepest = max(deepest, d)
        if d <= _MAX_EXPR_DEPTH:
            stack.extend((c, d + 1) for c in ast.iter_child_nodes(n))
    return deepest


def _number(s: str) -> float | None:
    try:
        return float(int(s, 0)) if len(s) <= 40 else float(s)
    except (ValueError, OverflowError):
        try:
            return float(s)
        except ValueError:
            return None


def _num(x: Any) -> float:
    return x if isinstance(x, float) else (float(x) if isinstance(x, int | bool) else math.nan)


def _eval(node: ast.AST, env: dict[str, Any]) -> float:
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.Name):
        return _num(env.get(node.id[2:], 0.0))
    if isinstance(node, ast.BinOp):
        return _BINOPS[type(node.op)](_eval(node.left, env), _eval(node.right, env))
    if isinstance(node, ast.UnaryOp):
        v = _eval(node.operand, env)
        return (
            -v
            if isinstance(node.op, ast.USub)
            else (float(not v) if isinstance(node.op, ast.Not) else v)
        )
    if isinstance(node, ast.Compare):
        left = _eval(node.left, env)
        for op, comp in zip(node.ops, node.comparators, strict=True):
            right = _eval(comp, env)
            if not _CMPOPS[type(op)](left, right):
                return 0.0
            left = right
        return 1.0
    if isinstance(node, ast.BoolOp):
        vals = [_eval(v, env) for v in node.values]
        return float(all(vals) if isinstance(node.op, ast.And) else any(vals))
    raise TypeError(type(node).__name__)  # pragma: no cover - excluded by _Expr._check


_NUMERIC = {
    ("int", 8): "i1",
    ("int", 16): "i2",
    ("int", 32): "i4",
    ("int", 64): "i8",
    ("uint", 8): "u1",
    ("uint", 16): "u2",
    ("uint", 32): "u4",
    ("uint", 64): "u8",
    ("float", 32): "f4",
    ("float", 64): "f8",
}


@dataclass(frozen=True, slots=True)
class _Read:
    var: str
    dtype: np.dtype | None  # None = raw
    octets: _Expr | None  # raw length
    value: _Expr | None  # asserted value


@dataclass(frozen=True, slots=True)
class _Loop:
    var: str | None
    start: _Expr | None
    end: _Expr | None
    increment: _Expr
    body: tuple


@dataclass(frozen=True, slots=True)
class _Seek:
    offset: _Expr
    whence: str


@dataclass(frozen=True, slots=True)
class _Set:
    var: str
    value: _Expr


@dataclass(frozen=True, slots=True)
class _If:
    condition: _Expr
    body: tuple


class _Sample:
    __slots__ = ()


_SAMPLE = _Sample()


def _compile(el: ET.Element, where: str) -> tuple:
    ops: list[object] = []
    for child in el:
        if not isinstance(child.tag, str):
            continue  # comments
        name = _local(child.tag)
        a = child.attrib
        if name == "read":
            ops.append(_compile_read(a, where))
        elif name == "loop":
            ops.append(
                _Loop(
                    a.get("var"),
                    _opt(a, "start", where),
                    _opt(a, "end", where),
                    _Expr(a.get("increment", "1"), where),
                    _compile(child, where),
                )
            )
        elif name == "sample":
            ops.append(_SAMPLE)
        elif name == "seek":
            whence = a.get("from", "")
            if whence not in ("start", "current", "end") or "offset" not in a:
                raise FormatError(
                    f"{where}: <seek> needs offset= and from=start|current|end, got {dict(a)}"
                )
            ops.append(_Seek(_Expr(a["offset"], where), whence))
        elif name == "set":
            if "var" not in a or "value" not in a:
                raise FormatError(f"{where}: <set> needs var= and value=, got {dict(a)}")
            ops.append(_Set(a["var"], _Expr(a["value"], where)))
        elif name == "if":
            if "condition" not in a:
                raise FormatError(f"{where}: <if> needs condition=")
            ops.append(_If(_Expr(a["condition"], where), _compile(child, where)))
        else:
            raise FormatError(f"{where}: unknown decoder operation <{name}>")
    return tuple(ops)


def _opt(a: dict[str, str], key: str, where: str) -> _Expr | None:
    return _Expr(a[key], where) if key in a else None


def _compile_read(a: dict[str, str], where: str) -> _Read:
    var = a.get("var", "_")
    kind = a.get("type", "raw")
    value = _opt(a, "value", where)
    if kind == "raw":
        if "octets" not in a:
            raise FormatError(f"{where}: <read type=raw> needs octets=")
        return _Read(var, None, _Expr(a["octets"], where), value)
    if ("bits" in a) == ("octets" in a):
        raise FormatError(f"{where}: <read var={var!r}> needs exactly one of bits= or octets=")
    try:
        bits = int(a["bits"]) if "bits" in a else 8 * int(a["octets"])
    except ValueError:
        raise FormatError(f"{where}: <read var={var!r}> has a non-integer size {a}") from None
    code = _NUMERIC.get((kind, bits))
    if code is None:
        raise FormatError(
            f"{where}: <read var={var!r}> type={kind!r} bits={bits} is not a supported "
            f"numeric type (int/uint 8-64, float 32/64)"
        )
    endian = a.get("endian", "big" if bits == 8 else "")
    if endian not in ("big", "little"):
        raise FormatError(
            f"{where}: <read var={var!r}> endian={endian!r} must be 'big' or 'little'"
        )
    return _Read(var, np.dtype((">" if endian == "big" else "<") + code), None, value)


class _Machine:
    """The general decoder interpreter: runs a compiled decoder over one payload."""

    def __init__(self, ops: tuple, wanted: tuple[str, ...], where: str) -> None:
        self.ops = ops
        self.wanted = wanted
        self.where = where

    def run(self, payload: bytes) -> list[tuple[Any, ...]]:
        self.buf = payload
        self.pos = 0
        self.env: dict[str, Any] = {}
        self.rows: list[tuple[Any, ...]] = []
        self.budget = 64 * len(payload) + 100_000  # a decoder that never ends is a corrupt file
        try:
            self._exec(self.ops)
        except _EndOfData:
            pass
        return self.rows

    def _tick(self) -> None:
        self.budget -= 1
        if self.budget < 0:
            raise FormatError(
                f"{self.where}: decoder does not terminate on a {len(self.buf)}-byte payload"
            )

    def _int(self, value: float, what: str) -> int:
        """A computed length/offset as an int; NaN or inf (``{$x / 0}``, ``{1 << 99}``) is an error."""
        if not math.isfinite(value):
            raise FormatError(f"{self.where}: decoder computes a {what} of {value!r}")
        return int(value)

    def _exec(self, ops: tuple) -> None:
        env = self.env
        for op in ops:
            self._tick()
            if isinstance(op, _Read):
                if op.dtype is None:
                    n = self._int(op.octets(env), "raw read length")  # type: ignore[misc]
                    if n < 0 or self.pos + n > len(self.buf):
                        raise _EndOfData
                    val: Any = self.buf[self.pos : self.pos + n]
                    self.pos += n
                else:
                    size = op.dtype.itemsize
                    if self.pos + size > len(self.buf):
                        raise _EndOfData
                    val = np.frombuffer(self.buf, op.dtype, count=1, offset=self.pos)[0].item()
                    self.pos += size
                if op.value is not None and op.dtype is not None and float(val) != op.value(env):
                    raise FormatError(
                        f"{self.where}: <read var={op.var!r}> gave {val}, the decoder "
                        f"requires {op.value.text!r}"
                    )
                env[op.var] = val
            elif op is _SAMPLE:
                self.rows.append(tuple(env.get(v, 0) for v in self.wanted))
            elif isinstance(op, _Loop):
                self._loop(op)
            elif isinstance(op, _Set):
                env[op.var] = op.value(env)
            elif isinstance(op, _Seek):
                off = self._int(op.offset(env), "seek offset")
                base = {"start": 0, "current": self.pos, "end": len(self.buf)}[op.whence]
                self.pos = min(max(0, base + off), len(self.buf))
            elif isinstance(op, _If):
                if op.condition(env):
                    self._exec(op.body)

    def _loop(self, op: _Loop) -> None:
        env = self.env
        if op.var is None:
            while True:  # ends when a read runs out of data (_EndOfData)
                self._tick()
                self._exec(op.body)
        var = op.var
        if op.start is not None:
            env[var] = op.start(env)
        while True:
            self._tick()
            inc = op.increment(env)
            if op.end is not None:
                cur, end = _num(env.get(var, 0.0)), op.end(env)
                if (inc >= 0 and cur >= end) or (inc < 0 and cur <= end):
                    return
            self._exec(op.body)
            if inc != 0:
                env[var] = _num(env.get(var, 0.0)) + inc


def _fast_shape(ops: tuple) -> tuple[np.dtype, np.dtype, str, str] | None:
    """(index dtype, value dtype, index var, value var) when the decoder is
    ``read I; loop var=I { read V (numeric); sample }`` (every eDAQ time-history decoder)."""
    if len(ops) != 2:
        return None
    first, loop = ops
    if not (
        isinstance(first, _Read)
        and first.dtype is not None
        and first.dtype.kind in "iu"
        and first.value is None
        and isinstance(loop, _Loop)
    ):
        return None
    if (
        loop.var != first.var
        or loop.start is not None
        or loop.end is not None
        or loop.increment.const != 1.0
        or len(loop.body) != 2
    ):
        return None
    rd, smp = loop.body
    if not (
        isinstance(rd, _Read)
        and rd.dtype is not None
        and rd.value is None
        and smp is _SAMPLE
        and rd.var != first.var
    ):
        return None
    return first.dtype, rd.dtype, first.var, rd.var


# ---------------------------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------------------------
@dataclass(slots=True)
class _Series:
    """Decoded (index, value) columns of one (group, decoder) pair, kept per block."""

    # (first index, all index values or None when they are first + arange(n), values, block offset)
    blocks: list[tuple[int, NDArray | None, NDArray, int]]
    dtype: np.dtype


class _Reader:
    def __init__(
        self, path: Path, buf: bytes, blocks: list[_Block], model: _Model, *, fast: bool
    ) -> None:
        self.path = path
        self.buf = buf
        self.model = model
        self.fast = fast
        self.by_group: dict[int, list[_Block]] = {}
        for b in blocks:
            self.by_group.setdefault(b.group, []).append(b)
        self.compiled: dict[str, tuple] = {}
        self.cache: dict[tuple[int, str, str, str], _Series] = {}

    def payload(self, b: _Block) -> bytes:
        return self.buf[b.start : b.end]

    def group_bytes(self, group: int) -> bytes:
        return b"".join(self.payload(b) for b in self.by_group.get(group, ()))

    def decoder(self, did: str, chan_name: str) -> tuple:
        if did not in self.model.decoders:
            raise FormatError(
                f"{self.path}: channel {chan_name!r} uses decoder {did!r}, "
                f"which the XML metadata does not define"
            )
        if did not in self.compiled:
            self.compiled[did] = _compile(self.model.decoders[did], f"{self.path}: decoder {did}")
        return self.compiled[did]

    def series(self, group: int, did: str, v_index: str, v_value: str, chan_name: str) -> _Series:
        key = (group, did, v_index, v_value)
        if key in self.cache:
            return self.cache[key]
        ops = self.decoder(did, chan_name)
        shape = _fast_shape(ops) if self.fast else None
        out: list[tuple[int, NDArray | None, NDArray, int]] = []
        if shape is not None and shape[2] == v_index and shape[3] == v_value:
            idt, vdt, _, _ = shape
            native = vdt.newbyteorder("=")
            for b in self.by_group.get(group, ()):
                n_bytes = b.end - b.start
                if n_bytes < idt.itemsize:
                    continue  # empty payload: end-of-group marker (or nothing to decode)
                start = int(np.frombuffer(self.buf, idt, count=1, offset=b.start)[0])
                n, rest = divmod(n_bytes - idt.itemsize, vdt.itemsize)
                if rest:
                    warnings.warn(
                        f"{self.path}: block at offset {b.offset} (group {group}): "
                        f"{rest} trailing bytes do not make a whole sample; ignored",
                        UserWarning,
                        stacklevel=5,
                    )
                vals = np.frombuffer(self.buf, vdt, count=n, offset=b.start + idt.itemsize)
                out.append((start, None, vals.astype(native, copy=False), b.offset))
            series = _Series(out, native)
        else:
            series = self._interpret(group, did, ops, v_index, v_value)
        self.cache[key] = series
        return series

    def _interpret(self, group: int, did: str, ops: tuple, v_index: str, v_value: str) -> _Series:
        dtype = _var_dtype(ops, v_value)
        machine = _Machine(ops, (v_index, v_value), f"{self.path}: decoder {did}")
        out: list[tuple[int, NDArray | None, NDArray, int]] = []
        for b in self.by_group.get(group, ()):
            rows = machine.run(self.payload(b))
            if not rows:
                continue
            idx = np.array([_num(r[0]) for r in rows], dtype=np.float64)
            try:
                vals = np.array([r[1] for r in rows], dtype=dtype)
            except (TypeError, ValueError):
                raise FormatError(
                    f"{self.path}: decoder {did}: variable {v_value!r} is not numeric "
                    f"in block at offset {b.offset}"
                ) from None
            if not (math.isfinite(idx[0]) and float(idx[0]).is_integer()):
                raise FormatError(
                    f"{self.path}: decoder {did}: sample index {idx[0]!r} in block at offset "
                    f"{b.offset} is not an integer"
                )
            out.append((int(idx[0]), idx, vals, b.offset))
        return _Series(out, dtype)


def _var_dtype(ops: tuple, var: str) -> np.dtype:
    """Native dtype of the reads into `var` when they all agree, else float64."""
    found: set[np.dtype] = set()

    def walk(seq: tuple) -> None:
        for op in seq:
            if isinstance(op, _Read) and op.var == var:
                found.add(
                    np.dtype(op.dtype.newbyteorder("=")) if op.dtype is not None else np.dtype("O")
                )
            elif isinstance(op, _Set) and op.var == var:
                found.add(np.dtype(np.float64))
            elif isinstance(op, _Loop | _If):
                walk(op.body)

    walk(ops)
    return found.pop() if len(found) == 1 and np.dtype("O") not in found else np.dtype(np.float64)


def _linear(xf: dict[str, str] | None, what: str) -> tuple[float, float] | None:
    """(scale, offset) of a linear transform, None when there is none; FormatError otherwise."""
    if xf is None:
        return None
    if "scale" not in xf and "offset" not in xf:
        raise _NotTimeHistory(f"{what} has a non-linear (index map) transform")
    try:
        return float(xf.get("scale", "1")), float(xf.get("offset", "0"))
    except ValueError:
        raise _NotTimeHistory(
            f"{what} has a transform with non-numeric scale/offset {xf}"
        ) from None


class _NotTimeHistory(Exception):
    """A sequential channel that cannot be read as a Channel (reason in the message)."""


def _schema(tags: dict[str, Any]) -> str:
    for key in (
        "core:schema",
        "somat:datamode_type",
        "DataModeType",
        "SIE:DataModeType",
        "DataMode",
    ):
        value = tags.get(key)
        if isinstance(value, str) and value.strip():
            return value.strip()
    return "unknown"


def _is_time_history(tags: dict[str, Any]) -> bool:
    def get(key: str) -> str:
        v = tags.get(key)
        return v.strip() if isinstance(v, str) else ""

    schema, dm_type = get("core:schema"), get("somat:datamode_type")
    if schema:
        return schema == "somat:sequential" and dm_type in ("", "time_history")
    if dm_type:
        return dm_type == "time_history"
    old = (get("DataModeType") or get("SIE:DataModeType")).upper()
    if old:
        return old in ("TIMHIS", "MS_TIMHIS")
    return (get("DataMode") or get("SIE:DataMode")).lower().startswith("timhis")


def _concrete(c: _Chan) -> bool:
    """A channel with data: every dim says where its data come from (else it is abstract)."""
    return bool(c.dims) and all(
        d.data is not None and (d.group or c.group) is not None for d in c.dims.values()
    )


def _tag_text(value: Any, reader: _Reader) -> str:
    if not isinstance(value, _GroupRef):
        return str(value)
    raw = reader.group_bytes(value.group)
    if value.format.startswith(_TEXT_FORMATS):
        return raw.decode("utf-8", errors="replace")
    return f"<{len(raw)} bytes of {value.format or 'binary data'} in group {value.group}>"


def _render(reader: _Reader, c: _Chan, name: str) -> Channel:
    """The Channel of a time-history SIE channel (raises _NotTimeHistory when it is not one)."""
    path = reader.path
    if 0 not in c.dims or 1 not in c.dims:
        raise _NotTimeHistory("it lacks dim 0 (time) or dim 1 (value)")
    d0, d1 = c.dims[0], c.dims[1]
    if d0.data is None or d1.data is None:  # not reached: _concrete() checked it
        raise _NotTimeHistory("a dim has no <data>")
    g0, g1 = d0.group or c.group, d1.group or c.group
    if g0 != g1 or d0.data[0] != d1.data[0]:
        raise _NotTimeHistory("its time and value dims come from different groups or decoders")
    try:
        group = int(str(g0))
    except ValueError:
        raise FormatError(f"{path}: channel {name!r}: group={g0!r} is not an integer") from None
    t_xf = _linear(d0.xform, "its time dim")
    v_xf = _linear(d1.xform, "its value dim")
    rate_tag = c.tags.get("core:sample_rate", d0.tags.get("core:sample_rate"))
    rate = _number(rate_tag.strip()) if isinstance(rate_tag, str) else None
    if t_xf is not None and t_xf[0] > 0:
        fs = 1.0 / t_xf[0]
        if rate and not math.isclose(rate, fs, rel_tol=1e-6):
            warnings.warn(
                f"{path}: channel {name!r}: core:sample_rate={rate:g} Hz disagrees with the "
                f"time transform (1/{t_xf[0]:g} s = {fs:g} Hz); using the transform",
                UserWarning,
                stacklevel=4,
            )
    elif rate and rate > 0 and math.isfinite(rate):
        fs = rate
    else:
        raise _NotTimeHistory("it has no time base (no time transform and no core:sample_rate)")
    did, v_i, v_v = d0.data[0], "v" + d0.data[1], "v" + d1.data[1]
    series = reader.series(group, did, v_i, v_v, name)

    pieces: list[NDArray] = []
    first: int | None = None
    expected: int | None = None
    for start, idx, vals, b_off in series.blocks:
        if len(vals) == 0:
            continue
        if expected is not None and start != expected:
            _gap(path, name, expected, start, b_off)
        if idx is not None:  # general interpreter: check every step inside the block too
            bad = np.flatnonzero(np.diff(idx) != 1)
            if bad.size:
                _gap(path, name, idx[bad[0]] + 1, idx[bad[0] + 1], b_off)
        first = start if first is None else first
        expected = start + len(vals)
        pieces.append(vals)
    data = np.concatenate(pieces) if pieces else np.empty(0, dtype=series.dtype)
    _warn_nan(data, f"{path.name} channel {name!r}")
    if data.dtype.kind not in "iuf":
        raise _NotTimeHistory(f"its values decode as {data.dtype}, not numbers")
    first_index = 0 if first is None else first
    if t_xf is not None and t_xf[0] > 0:
        start_time = first_index * t_xf[0] + t_xf[1]
    else:
        start_time = first_index / fs
    scale, offset = v_xf if v_xf is not None else (1.0, 0.0)
    if not (math.isfinite(scale) and scale != 0 and math.isfinite(offset)):
        raise FormatError(
            f"{path}: channel {name!r}: value transform scale={scale!r} offset={offset!r} "
            f"must be finite with scale != 0"
        )
    raw_unit = next((d1.tags[k] for k in _UNIT_TAGS if isinstance(d1.tags.get(k), str)), "")
    unit = units.canonical(raw_unit.strip(), source=f"{path.name} channel {name!r}")
    meta: dict[str, object] = {k: _tag_text(v, reader) for k, v in c.tags.items()}
    for d in (d0, d1, *(d for i, d in sorted(c.dims.items()) if i > 1)):
        meta.update({f"dim{d.index}/{k}": _tag_text(v, reader) for k, v in d.tags.items()})
    meta.update(
        {
            "sie:channel_id": c.id,
            "sie:name": c.name,
            "sie:group": str(group),
            "sie:schema": _schema(c.tags),
        }
    )
    if c.test is not None:
        meta["sie:test_id"] = c.test
    return Channel(
        name=name,
        data=data,
        fs=fs,
        unit=unit,
        role=units.role_for_unit(unit),  # type: ignore[arg-type]
        start_time=start_time,
        scale=scale,
        offset=offset,
        first_sample=int(first_index),
        metadata=meta,
    )


def _warn_nan(data: NDArray, where: str) -> None:
    if data.dtype.kind == "f":
        n_nan = int(np.count_nonzero(np.isnan(data)))
        if n_nan:
            warnings.warn(
                f"{where}: {n_nan} of {data.size} samples are NaN (kept)", UserWarning, stacklevel=5
            )


def _gap(path: Path, name: str, expected: float, got: float, b_off: int) -> None:
    raise FormatError(
        f"{path}: channel {name!r}: data are not contiguous: sample index jumps from "
        f"{expected:.0f} to {got:.0f} (block at offset {b_off}); vibkit does not paste "
        f"gapped blocks together"
    )


def _unique_names(chans: list[_Chan]) -> tuple[dict[str, str], list[str]]:
    """Channel id -> unique name (the SIE name, prefixed ``test<id>/`` where two share it)."""
    base = {c.id: c.name or f"ch{c.id}" for c in chans}
    counts: dict[str, int] = {}
    for n in base.values():
        counts[n] = counts.get(n, 0) + 1
    names: dict[str, str] = {}
    renamed: list[str] = []
    for c in chans:
        n = base[c.id]
        if counts[n] > 1:
            n = f"test{c.test}/{n}" if c.test is not None else n
            renamed.append(n)
        names[c.id] = n
    seen: dict[str, int] = {}
    for n in names.values():
        seen[n] = seen.get(n, 0) + 1
    for cid, n in list(names.items()):
        if seen[n] > 1:  # still shared (same test, or no test): the channel id settles it
            names[cid] = f"{n}#ch{cid}"
            renamed.append(names[cid])
    return names, renamed


# ---------------------------------------------------------------------------------------------
# public entry point
# ---------------------------------------------------------------------------------------------
def read(path: str | Path, *, verify_crc: bool = True, _fast: bool = True) -> Recording:
    """Read an HBM SoMat eDAQ/eDAQXR ``.sie`` file.

    Parameters
    ----------
    path : str or Path
        The SIE file (SIE 0.1 or 1.0 XML dialect).
    verify_crc : bool
        Check the CRC-32 of every block whose stored checksum is not 0 (0 = "not computed").

    Returns
    -------
    Recording
        One Channel per time-history channel (``somat:sequential`` / 0.1 ``timhis``): samples in
        the stored dtype (integer counts stay integers with ``scale``/``offset`` of the value
        dimension's transform), ``fs`` from the time transform (or ``core:sample_rate``),
        ``first_sample`` = the decoded start index, every SIE tag in ``Channel.metadata``
        (dimension tags as ``dim<i>/<tag>``). Recording metadata: ``sie:version``, the file-level
        tags, test tags as ``test<id>/<tag>``, ``start_time`` (ISO 8601) of the first test, and
        ``sie_other_channels`` (name and schema of every channel that is not a time history).

    Raises
    ------
    FormatError
        Truncated file, missing sync word, size fields that disagree or reach beyond the end of
        the file, CRC mismatch, XML that does not parse, a channel whose decoder is not defined
        or cannot be run, or a channel whose data blocks are not contiguous.
    """
    path = Path(path)
    with _mapped(path) as buf:
        return _read(path, buf, verify_crc=verify_crc, fast=_fast)


def _check_index(buf: bytes, blocks: list[_Block], path: Path) -> None:
    """Warn about index (group 1) entries that do not point at a block of the group they name."""
    at = {b.offset: b.group for b in blocks}
    bad: list[str] = []
    for b in blocks:
        if b.group != 1:
            continue
        n = (b.end - b.start) // 12
        pairs = np.frombuffer(
            buf, dtype=[("offset", ">u8"), ("group", ">u4")], count=n, offset=b.start
        )
        for off, grp in zip(pairs["offset"].tolist(), pairs["group"].tolist(), strict=True):
            if at.get(off) != grp:
                bad.append(f"offset {off} (group {grp}) in the index block at offset {b.offset}")
    if bad:
        warnings.warn(
            f"{path}: {len(bad)} block-index entries do not match the blocks (index ignored; the file "
            f"is read front to back): {'; '.join(bad[:3])}{' ...' if len(bad) > 3 else ''}",
            UserWarning,
            stacklevel=4,
        )


def _read(path: Path, buf: bytes, *, verify_crc: bool, fast: bool) -> Recording:
    blocks = _scan_blocks(buf, path, verify_crc=verify_crc)
    _check_index(buf, blocks, path)
    xml = b"".join(buf[b.start : b.end] for b in blocks if b.group == 0)
    if not xml:
        raise FormatError(f"{path}: no XML metadata (no group-0 block): not a readable SIE file")
    model = _parse_xml(xml, path)
    reader = _Reader(path, buf, blocks, model, fast=fast)

    concrete = [c for c in model.chans.values() if _concrete(c)]
    for c in concrete:
        for d in c.dims.values():
            if d.data is not None:  # always, by _concrete(); every decoder must exist and compile
                reader.decoder(d.data[0], c.name or f"ch{c.id}")
    histories = [c for c in concrete if _is_time_history(c.tags)]
    names, renamed = _unique_names(histories)
    if renamed:
        warnings.warn(
            f"{path.name}: channel names shared by several SIE channels were made unique: "
            f"{', '.join(renamed)}",
            UserWarning,
            stacklevel=3,
        )
    channels: list[Channel] = []
    others: list[dict[str, str]] = []
    for c in concrete:
        if c.id in names:
            try:
                channels.append(_render(reader, c, names[c.id]))
                continue
            except _NotTimeHistory as why:
                reason = f"not read as a time history: {why}"
        else:
            reason = "not a time history"
        others.append(
            {
                "name": c.name or f"ch{c.id}",
                "schema": _schema(c.tags),
                "channel_id": c.id,
                "reason": reason,
            }
        )
    if others:
        listed = ", ".join(f"{o['name']} ({o['schema']})" for o in others)
        warnings.warn(
            f"{path.name}: {len(others)} SIE channel(s) are not read as channels (listed in "
            f"metadata 'sie_other_channels'): {listed}",
            UserWarning,
            stacklevel=3,
        )

    meta: dict[str, object] = {"sie:version": model.version}
    meta.update(
        {k: _tag_text(v, reader) for k, v in model.tags.items() if k not in _STRUCTURAL_TAGS}
    )
    for t in model.tests.values():
        meta.update({f"test{t.id}/{k}": _tag_text(v, reader) for k, v in t.tags.items()})
    for t in model.tests.values():
        start = t.tags.get("core:start_time", t.tags.get("StartTime"))
        if isinstance(start, str) and start.strip():
            meta["start_time"] = start.strip()
            break
    setup = model.tags.get("core:setup_name", model.tags.get("SIE:TCE_SetupName"))
    if isinstance(setup, str) and setup.strip():
        meta["test"] = setup.strip()
    meta["sie_other_channels"] = others
    return Recording(tuple(channels), meta)
