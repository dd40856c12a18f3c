"""YAML files read strictly: a safe loader that refuses anchors, aliases and duplicate keys,
reads numbers as YAML 1.2 writes them, and bounds the file's size; and :func:`show`, the bounded
rendering of a value from a file in one-line error messages. Catalogs, gripper files and run
configurations are read through it."""

from __future__ import annotations

import re
import reprlib
import unicodedata
from pathlib import Path
from typing import Any

import yaml

from tipforge.errors import CatalogError

#: Largest catalog file read: catalogs are small text files (the shipped ones are a few kB; ten
#: thousand objects fit in about 2 MB), and a bigger file is not a catalog.
MAX_CATALOG_BYTES = 16 * 1024 * 1024

_SHOWN = reprlib.Repr()
_SHOWN.maxstring, _SHOWN.maxother, _SHOWN.maxlist, _SHOWN.maxdict, _SHOWN.maxlevel = 60, 60, 6, 4, 2


def show(value: Any) -> str:
    """``repr(value)``, bounded (about 80 characters, nested lists and mappings cut short), for
    error messages: a message never renders an unbounded value from a file."""
    return _SHOWN.repr(value)


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses anchors and aliases (shared nodes make a few hundred
    bytes expand to gigabytes when rendered) and duplicate keys (the second silently wins)."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
            raise yaml.constructor.ConstructorError(
                None, None, f"YAML anchors and aliases are not allowed (&{event.anchor} / "
                f"*{event.anchor}): write the value out", event.start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, str | int | float | bool) and key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {show(key)} (first at line "
                    f"{seen[key].line + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


# Numbers as YAML 1.2 writes them: PyYAML follows YAML 1.1, where 1e6 and 1.0e6 (no dot or no
# exponent sign) are strings, so a density written the way everyone writes it would be refused.
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _text_of(file: Path) -> str:
    """A YAML file's text: at most ``MAX_CATALOG_BYTES`` read (a file whose size the system
    does not know, as under /proc, is bounded by what is read), UTF-8, and no control
    character but tab and line breaks (a NUL byte or random bytes are not a text file, and a
    control character would reach the terminal of whoever reads the error)."""
    with open(file, "rb") as fh:
        data = fh.read(MAX_CATALOG_BYTES + 1)
    if len(data) > MAX_CATALOG_BYTES:
        raise CatalogError(f"{file}: more than {MAX_CATALOG_BYTES // 2**20} MB is too large for "
                           f"a catalog")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CatalogError(f"{file}: not a UTF-8 text file (byte 0x{data[exc.start]:02x} at "
                           f"offset {exc.start})") from None
    bad = next((i for i, ch in enumerate(text)
                if ch not in "\t\n\r" and unicodedata.category(ch) == "Cc"), None)
    if bad is not None:
        line = text.count("\n", 0, bad) + 1
        raise CatalogError(f"{file}: line {line}: not a text file (control character "
                           f"U+{ord(text[bad]):04X})")
    return text


def safe_yaml(path: str | Path) -> Any:
    """Parse a YAML file with :class:`_StrictLoader`; errors are :class:`CatalogError` naming
    the file and the line."""
    file = Path(path)
    size = file.stat().st_size
    if size > MAX_CATALOG_BYTES:
        raise CatalogError(f"{file}: {size / 2**20:.1f} MB is too large for a catalog (at most "
                           f"{MAX_CATALOG_BYTES // 2**20} MB)")
    loader = _StrictLoader(_text_of(file))
    try:
        return loader.get_single_data()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = (exc.problem or str(exc))[:200]
        if not isinstance(exc, yaml.constructor.ConstructorError):
            problem = f"not valid YAML: {problem}"
        raise CatalogError(f"{file}: {where}{problem}") from None
    except yaml.YAMLError as exc:
        raise CatalogError(f"{file}: not valid YAML: {str(exc)[:200]}") from None
    finally:
        loader.dispose()
