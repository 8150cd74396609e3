"""Bounded YAML reading with positions.

Values follow ``safe_load`` semantics, but the document is built in one pass over the parser's
events, with an explicit stack (no recursion), so no file can make the loader recurse, hang or
exhaust memory:

- a file is at most :data:`MAX_BYTES` long and nests at most :data:`MAX_DEPTH` levels deep;
- an alias (``*a``) shares the anchored value; the document may expand to at most
  :data:`MAX_NODES` values counting every alias expansion (a "billion laughs" file is refused
  at the alias that crosses the budget), and an alias inside its own anchor is refused;
- a number is at most :data:`MAX_NUMBER_CHARS` characters, and every conversion error
  (``!!int 'x'``, ``!!timestamp 'junk'``, a 5000-digit integer) is a located error;
- only the standard scalar tags are read; ``!!set``, ``!!omap`` and Python tags are refused.

Positions are kept as a tree parallel to the data and looked up on demand
(:meth:`Located.where`), so an alias's subtree is never walked again.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml import events as ev
from yaml.constructor import SafeConstructor
from yaml.nodes import ScalarNode
from yaml.resolver import Resolver

from dirl_cli.core.errors import ConfigError

MAX_BYTES = 4 * 1024 * 1024
"""Largest YAML file read (4 MiB; the largest valid rooms file, 10,000 rooms with every
door listed, is under 0.5 MB)."""
MAX_DEPTH = 64
"""Deepest nesting of lists and mappings (the shipped files nest at most 5 levels)."""
MAX_NODES = 1_000_000
"""Values in a document, every alias expansion counted."""
MAX_NUMBER_CHARS = 1000
"""Longest number literal (longer ones only serve to make int conversion quadratic)."""

try:  # libyaml's event parser when installed (the same events, faster)
    from yaml.cyaml import CParser as _Parser
except ImportError:  # pragma: no cover
    from yaml.loader import Loader as _Parser  # the pure-Python reader/scanner/parser

_TAG = "tag:yaml.org,2002:"
_SCALAR_TAGS = {_TAG + t for t in ("null", "bool", "int", "float", "str", "binary", "timestamp")}
_PLAIN_INT = re.compile(r"-?(?:0|[1-9][0-9]{0,17})")  # YAML 1.1 decimal ints, no `_`
_NUMBER_TAGS = {_TAG + "int", _TAG + "float"}
_MERGE = _TAG + "merge"
_CONVERSION_ERRORS = (
    ValueError,
    TypeError,
    AttributeError,
    OverflowError,
    KeyError,
    IndexError,
    yaml.YAMLError,
)


class _Pos:
    """Positions of one collection: its own (line, col) and its children's trees."""

    __slots__ = ("kids", "mark")

    def __init__(self, mark: tuple[int, int], kids: list | dict):
        self.mark = mark
        self.kids = kids  # list of trees, or {key: (key mark, tree)}


def _mark_of(tree) -> tuple[int, int]:
    return tree.mark if isinstance(tree, _Pos) else tree


@dataclass
class Located:
    """A parsed YAML document plus the positions of its values and keys."""

    path: Path
    text: str
    data: Any
    tree: Any = None  # (line, col) for a scalar, a _Pos for a collection

    def where(self, *keys: Any, key: bool = False) -> tuple[int | None, int | None]:
        """(line, col) of the value (or the key) at ``keys``; falls back to the deepest
        enclosing value that exists."""
        if self.tree is None:
            return (1, 1)
        node, key_mark = self.tree, None
        for k in keys:
            kids = node.kids if isinstance(node, _Pos) else None
            if isinstance(kids, dict):
                try:
                    hit = kids.get(k)
                except TypeError:  # an unhashable key asked for
                    hit = None
                if hit is None:
                    break
                key_mark, node = hit
            elif isinstance(kids, list) and isinstance(k, int) and 0 <= k < len(kids):
                key_mark, node = None, kids[k]
            else:
                break
        if key and key_mark is not None:
            return key_mark
        return _mark_of(node)

    def error(self, message: str, *keys: Any, key: bool = False) -> ConfigError:
        line, col = self.where(*keys, key=key)
        return ConfigError(message, path=self.path, line=line, col=col, source=self.text)


def read_text_bounded(path: Path, what: str = "YAML file", limit: int = MAX_BYTES) -> str:
    """A UTF-8 text file of at most ``limit`` bytes, or a :class:`ConfigError` saying why not."""
    from dirl_cli.files import safeio

    try:
        with safeio.opened(path) as f:  # a FIFO or device: refused, never a hang
            raw = f.read(limit + 1)
    except safeio.NotRegular as e:
        raise ConfigError(f"{e.strerror}, expected a {what}", path=path) from None
    except FileNotFoundError:
        raise ConfigError("file not found", path=path) from None
    except IsADirectoryError:
        raise ConfigError(f"is a directory, expected a {what}", path=path) from None
    except (OSError, ValueError) as e:  # ValueError: a NUL byte in the path
        raise ConfigError(f"cannot read: {getattr(e, 'strerror', None) or e}", path=path) from None
    if len(raw) > limit:
        raise ConfigError(
            f"too large for a {what} (more than {limit // (1024 * 1024)} MiB)", path=path
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"not a UTF-8 text file ({e.reason})", path=path) from None


def load_yaml(path: str | Path, text: str | None = None) -> Located:
    """Read one YAML document, bounded as the module says; errors are :class:`ConfigError`
    with the file, line and column."""
    path = Path(path)
    if text is None:
        text = read_text_bounded(path)
    elif len(text) > MAX_BYTES:
        raise ConfigError(
            f"too large for a YAML file (more than {MAX_BYTES} characters)", path=path
        )
    try:
        data, tree = _Builder(text).build()
    except _Refused as e:
        raise ConfigError(e.args[0], path=path, line=e.line, col=e.col, source=text) from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark else None
        col = mark.column + 1 if mark else None
        what = e.problem or e.context or "invalid YAML"
        raise ConfigError(
            f"invalid YAML: {what}", path=path, line=line, col=col, source=text
        ) from None
    except yaml.reader.ReaderError as e:
        line, col = _line_col(text, e.position)
        raise ConfigError(
            f"invalid YAML: {e.reason}", path=path, line=line, col=col, source=text
        ) from None
    except yaml.YAMLError as e:
        raise ConfigError(f"invalid YAML: {e}", path=path) from None
    except UnicodeEncodeError:
        raise ConfigError("invalid YAML: text with a lone surrogate character", path=path) from None
    return Located(path=path, text=text, data=data, tree=tree)


def _line_col(text: str, position: int) -> tuple[int, int]:
    head = text[:position]
    line = head.count("\n") + 1
    return line, position - (head.rfind("\n") + 1) + 1


class _Refused(Exception):
    """A document that parses but is outside the loader's bounds (internal)."""

    def __init__(self, message: str, mark):
        super().__init__(message)
        if isinstance(mark, tuple):  # already (line, col), 1-based
            self.line, self.col = mark
        else:
            self.line, self.col = mark.line + 1, mark.column + 1


class _Frame:
    __slots__ = ("anchor", "data", "is_map", "key", "key_mark", "kids", "mark", "merges", "size")

    def __init__(self, is_map: bool, mark: tuple[int, int], anchor: str | None):
        self.is_map = is_map
        self.data: Any = {} if is_map else []
        self.kids: Any = {} if is_map else []
        self.mark = mark
        self.anchor = anchor
        self.key: Any = _NO_KEY
        self.key_mark: tuple[int, int] | None = None
        self.merges: list = []
        self.size = 1


_NO_KEY = object()
_MERGE_KEY = object()


class _Builder:
    """One pass over the parser's events -> (data, position tree)."""

    def __init__(self, text: str):
        self.parser = _Parser(text)
        self.resolver = Resolver()
        self.constructor = SafeConstructor()
        self.anchors: dict[str, tuple[Any, Any, int]] = {}  # name -> (data, tree, size)
        self.open: set[str] = set()  # anchors of collections still being read
        self.nodes = 0

    def build(self) -> tuple[Any, Any]:
        try:
            return self._build()
        finally:
            dispose = getattr(self.parser, "dispose", None)
            if dispose is not None:
                dispose()

    def _build(self) -> tuple[Any, Any]:
        get = self.parser.get_event
        get()  # StreamStart
        event = get()
        if isinstance(event, ev.StreamEndEvent):
            return None, None
        result = self._document(get)
        event = get()
        if not isinstance(event, ev.StreamEndEvent):
            raise _Refused(
                "a file holds one YAML document; found a second one (`---`)", event.start_mark
            )
        return result

    def _document(self, get) -> tuple[Any, Any]:
        stack: list[_Frame] = []
        root: tuple[Any, Any] | None = None
        while True:
            event = get()
            if isinstance(event, ev.DocumentEndEvent):
                return root if root is not None else (None, None)
            mark = (event.start_mark.line + 1, event.start_mark.column + 1)
            if isinstance(event, ev.SequenceEndEvent | ev.MappingEndEvent):
                frame = stack.pop()
                if frame.anchor is not None:
                    self.open.discard(frame.anchor)
                self._apply_merges(frame)
                value = (frame.data, _Pos(frame.mark, frame.kids), frame.size)
                if frame.anchor is not None:
                    self.anchors[frame.anchor] = value
            elif isinstance(event, ev.SequenceStartEvent | ev.MappingStartEvent):
                self._collection_tag(event)
                if len(stack) >= MAX_DEPTH:
                    raise _Refused(f"nested more than {MAX_DEPTH} levels deep", event.start_mark)
                self._count(1, event.start_mark)
                is_map = isinstance(event, ev.MappingStartEvent)
                frame = _Frame(is_map, mark, event.anchor)
                if event.anchor is not None:
                    self.open.add(event.anchor)
                stack.append(frame)
                continue
            elif isinstance(event, ev.AliasEvent):
                value = self._alias(event)
            else:  # ScalarEvent
                value = self._scalar(event, mark)
            if value[0] is _MERGE_KEY and not (
                stack and stack[-1].is_map and stack[-1].key is _NO_KEY
            ):
                raise _Refused("`<<` (a merge key) can only be a mapping key", event.start_mark)
            if not stack:
                root = value[:2]
                continue
            self._add(stack, value, mark, event)

    def _add(self, stack: list[_Frame], value, mark, event) -> None:
        data, tree, size = value
        top = stack[-1]
        top.size += size
        if not top.is_map:
            top.data.append(data)
            top.kids.append(tree)
            return
        if top.key is _NO_KEY:  # this value is a key
            if isinstance(tree, _Pos):
                raise _Refused(
                    "a mapping key must be a plain value, not a list or mapping", tree.mark
                )
            if data is _MERGE_KEY:
                top.key, top.key_mark = _MERGE_KEY, mark
                return
            try:
                hash(data)
            except TypeError:
                raise _Refused(
                    "this mapping key cannot be used as a key", event.start_mark
                ) from None
            top.key, top.key_mark = data, mark
            return
        if top.key is _MERGE_KEY:
            top.merges.append((value, event.start_mark))
        else:
            top.data[top.key] = data
            top.kids[top.key] = (top.key_mark, tree)
        top.key = _NO_KEY

    def _apply_merges(self, frame: _Frame) -> None:
        """``<<: *a`` / ``<<: [*a, *b]``: keys of the merged mappings that the mapping does
        not set itself (earlier merges win, as in YAML 1.1)."""
        for (data, tree, _), start in frame.merges:
            if isinstance(data, dict):
                sources = [(data, tree)]
            elif isinstance(data, list) and all(isinstance(d, dict) for d in data):
                sources = list(zip(data, tree.kids, strict=True))
            else:
                raise _Refused("a merge key `<<` takes a mapping or a list of mappings", start)
            for sdata, stree in sources:
                for k, v in sdata.items():
                    if k not in frame.data:
                        frame.data[k] = v
                        frame.kids[k] = stree.kids[k]

    def _count(self, n: int, mark) -> None:
        self.nodes += n
        if self.nodes > MAX_NODES:
            raise _Refused(
                f"the document expands to more than {MAX_NODES:,} values (aliases counted each "
                "time they are used)",
                mark,
            )

    def _alias(self, event) -> tuple[Any, Any, int]:
        name = event.anchor
        if name in self.open:
            raise _Refused(
                f"alias `*{name}` is inside its own anchor `&{name}` (recursive)", event.start_mark
            )
        if name not in self.anchors:
            raise _Refused(f"alias `*{name}` has no anchor `&{name}` before it", event.start_mark)
        data, tree, size = self.anchors[name]
        self._count(size, event.start_mark)
        # the alias's own position is where it is written; its children's are the anchor's
        here = (event.start_mark.line + 1, event.start_mark.column + 1)
        return data, (_Pos(here, tree.kids) if isinstance(tree, _Pos) else here), size

    def _collection_tag(self, event) -> None:
        tag = event.tag
        if tag is None or tag == "!" or tag in (_TAG + "seq", _TAG + "map"):
            return
        raise _Refused(f"the YAML tag `{_short(tag)}` is not supported here", event.start_mark)

    def _scalar(self, event, mark) -> tuple[Any, Any, int]:
        self._count(1, event.start_mark)
        tag = event.tag
        if tag is None and event.style is None and _PLAIN_INT.fullmatch(event.value):
            value = int(event.value)  # fast path: what the resolver and constructor would give
            if event.anchor is not None:
                self.anchors[event.anchor] = (value, mark, 1)
            return value, mark, 1
        if tag is None or tag == "!":
            tag = self.resolver.resolve(ScalarNode, event.value, event.implicit)
        if tag == _MERGE:
            value = _MERGE_KEY
        else:
            if tag not in _SCALAR_TAGS:
                raise _Refused(
                    f"the YAML tag `{_short(tag)}` is not supported here", event.start_mark
                )
            if tag in _NUMBER_TAGS and len(event.value) > MAX_NUMBER_CHARS:
                raise _Refused(
                    f"a number of {len(event.value)} characters (at most {MAX_NUMBER_CHARS})",
                    event.start_mark,
                )
            node = ScalarNode(tag, event.value, event.start_mark, event.end_mark, event.style)
            fn = self.constructor.yaml_constructors[tag]
            try:
                value = fn(self.constructor, node)
            except _CONVERSION_ERRORS:
                raise _Refused(
                    f"cannot read {_clip(event.value)!r} as `{_short(tag)}`", event.start_mark
                ) from None
        if event.anchor is not None:
            self.anchors[event.anchor] = (value, mark, 1)
        return value, mark, 1


def _short(tag: str) -> str:
    return "!!" + tag.removeprefix(_TAG) if tag.startswith(_TAG) else _clip(tag)


def _clip(s: str, n: int = 40) -> str:
    return s if len(s) <= n else s[:n] + "..."
