"""Writing TOML (the standard library only reads it): the values and tables of our own
configuration files, so that what we write reads back as the same document."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["toml_document", "toml_key", "toml_value"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(key: str) -> str:
    """A key: bare when it can be, else quoted."""
    return key if _BARE_KEY.match(key) else json.dumps(key)


def toml_value(value: Any) -> str:
    """``value`` as a TOML value (mappings as inline tables; keys set to None left out, as
    TOML has no null). ``TypeError`` for what TOML cannot hold."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)  # inf, -inf and nan are TOML too
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, os.PathLike):
        return json.dumps(os.fspath(value))
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{toml_key(str(k))} = {toml_value(v)}"
                               for k, v in value.items() if v is not None) + "}"
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} ({type(value).__name__}) in TOML")


def _table(table: Mapping, prefix: str, lines: list[str]) -> None:
    values = [(k, v) for k, v in table.items() if v is not None and not isinstance(v, Mapping)]
    tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    if prefix and (values or not tables):
        lines.append(f"\n[{prefix}]")
    lines.extend(f"{toml_key(str(k))} = {toml_value(v)}" for k, v in values)
    for k, v in tables:
        _table(v, f"{prefix}.{toml_key(str(k))}" if prefix else toml_key(str(k)), lines)


def toml_document(doc: Mapping, header: str = "") -> str:
    """A whole document: top-level keys first, then one ``[table]`` per mapping (nested
    mappings as ``[a.b]``); ``header`` lines become comments."""
    lines = [f"# {line}" for line in header.splitlines()]
    _table(doc, "", lines)
    return "\n".join(lines) + "\n"
