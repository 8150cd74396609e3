"""YAML reading with positions: values come from ``safe_load`` semantics, and every key and
value keeps its line and column so errors can point at the place in the file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from dirl_cli.errors import ConfigError


@dataclass
class Located:
    """A parsed YAML document plus the positions of its nodes, keyed by path tuples."""

    path: Path
    text: str
    data: Any
    marks: dict[tuple, tuple[int, int]] = field(default_factory=dict)  # value positions
    key_marks: dict[tuple, tuple[int, int]] = field(default_factory=dict)  # key positions

    def where(self, *keys: Any, key: bool = False) -> tuple[int | None, int | None]:
        """(line, col) of the value (or the key) at ``keys``; falls back to the parent."""
        table = self.key_marks if key else self.marks
        k = tuple(keys)
        while k:
            if k in table:
                return table[k]
            if k in self.marks:
                return self.marks[k]
            k = k[:-1]
        return self.marks.get((), (1, 1))

    def error(self, message: str, *keys: Any, key: bool = False) -> ConfigError:
        line, col = self.where(*keys, key=key)
        return ConfigError(message, path=self.path, line=line, col=col, source=self.text)


def _walk(node: yaml.Node, prefix: tuple, marks: dict, key_marks: dict) -> None:
    marks[prefix] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode):
        for knode, vnode in node.value:
            k = knode.value
            key_marks[(*prefix, k)] = (knode.start_mark.line + 1, knode.start_mark.column + 1)
            _walk(vnode, (*prefix, k), marks, key_marks)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _walk(item, (*prefix, i), marks, key_marks)


def load_yaml(path: str | Path, text: str | None = None) -> Located:
    """Read a YAML file with ``safe_load``; errors become :class:`ConfigError` with position."""
    path = Path(path)
    if text is None:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError("file not found", path=path) from None
        except IsADirectoryError:
            raise ConfigError("is a directory, expected a YAML file", path=path) from None
        except UnicodeDecodeError as e:
            raise ConfigError(f"not a UTF-8 text file ({e.reason})", path=path) from None
        except OSError as e:
            raise ConfigError(f"cannot read: {e.strerror}", path=path) from None
    try:
        data = yaml.safe_load(text)
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark else None
        col = mark.column + 1 if mark else None
        what = e.problem or e.context or "invalid YAML"
        raise ConfigError(
            f"invalid YAML: {what}", path=path, line=line, col=col, source=text
        ) from None
    except yaml.YAMLError as e:
        raise ConfigError(f"invalid YAML: {e}", path=path) from None
    marks: dict = {}
    key_marks: dict = {}
    if node is not None:
        _walk(node, (), marks, key_marks)
    return Located(path=path, text=text, data=data, marks=marks, key_marks=key_marks)
