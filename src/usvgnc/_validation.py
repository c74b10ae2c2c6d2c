"""What every configuration and input file shares: strict types, limits, one-line errors.

Every configuration file (scenario, campaign, comparison) is validated with pydantic; its
first error becomes one line ``SOURCE: dotted.key: problem``. :func:`first_error` gives
the dotted key's parts and the problem in the words every format shares (an unknown key,
a missing key, a bad value echoed back); each format may reword its own cases before
:func:`one_line` joins them. The line never holds a newline or another control
character (:func:`clean`), and a value echoed back is cut to :data:`ECHO_CHARS`.

:data:`STRICT` is the model configuration of the configuration sections: unknown keys are
errors, numbers must be finite, and no string or boolean is coerced into a number (nor a
number into a boolean); an integer is a valid float (TOML ``duration = 300``). Containers
(pairs, lists of points) are annotated :data:`LAX` so that a TOML array is a valid tuple.

Files a user names are read by :func:`read_text_file`: regular files only (a FIFO, a
device or a directory is refused without being opened for reading, so nothing blocks), at
most :data:`MAX_FILE_BYTES`, no NUL in the name. Parsed documents are checked for nesting
by :func:`nesting_depth` against :data:`MAX_NESTING`.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Mapping

from pydantic import ConfigDict, Strict, ValidationError

__all__ = [
    "ECHO_CHARS",
    "LAX",
    "MAX_COORD_M",
    "MAX_FILE_BYTES",
    "MAX_NESTING",
    "MAX_PATH_LENGTH_M",
    "MAX_POINTS",
    "MAX_RECORD_ROWS",
    "STRICT",
    "UnreadableFileError",
    "clean",
    "echo",
    "first_error",
    "nesting_depth",
    "not_a_regular_file",
    "one_line",
    "read_text_file",
]

STRICT = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)
"""Model configuration of every configuration section (module docstring)."""

LAX = Strict(False)
"""Annotation of a container field of a :data:`STRICT` model: a list is a valid tuple (and
a tuple a valid list); the numbers inside stay strict."""

MAX_FILE_BYTES = 50 * 1024 * 1024
"""Largest file read as a scenario, campaign, comparison or path file (50 MiB)."""

MAX_NESTING = 32
"""Deepest nesting of tables and arrays in a TOML or JSON document (GeoJSON needs 6)."""

MAX_COORD_M = 100_000.0
"""Largest |x| or |y| (m) of a point in the local NED frame: 100 km, the scale at which a
flat local frame still holds for a 2-5 m USV's missions."""

MAX_PATH_LENGTH_M = 200_000.0
"""Longest path (m) of the kinds that are resampled every 0.5 m (arc, polyline, spline,
waypoint files): 400,000 samples."""

MAX_POINTS = 1_000_000
"""Most points in a ``[path]`` list or a path file."""

MAX_RECORD_ROWS = 2_000_000
"""Most rows a run may record (``duration / dt + 1``): the whole record is held in memory,
38 columns of 8 bytes, 608 MB at this limit."""

ECHO_CHARS = 60
"""Longest value echoed back in an error message (longer ones are cut with ``...``)."""

_MAX_LINE_CHARS = 2000


class UnreadableFileError(Exception):
    """A file could not be read as a text file; the message says why (no file name)."""


def clean(text: str, limit: int = _MAX_LINE_CHARS) -> str:
    """``text`` on one printable line: control characters escaped (``\\n`` -> ``\\\\n``),
    cut to ``limit`` characters."""
    out = []
    for ch in str(text):
        if ch.isprintable() or ch == " ":
            out.append(ch)
        else:
            out.append(ch.encode("unicode_escape").decode("ascii"))
    line = "".join(out)
    return line if len(line) <= limit else line[:limit - 3] + "..."


def echo(value) -> str:
    """``repr(value)`` cut to :data:`ECHO_CHARS` characters, for error messages."""
    text = repr(value)
    return text if len(text) <= ECHO_CHARS else text[:ECHO_CHARS - 3] + "..."


def first_error(exc: ValidationError, prefix: tuple = ()) -> tuple[dict, list[str], str]:
    """``(error, key_parts, problem)`` of the first error of ``exc``.

    ``prefix``: key parts above the validated model (e.g. ``("vehicle", "params")``). A
    validator's own message is said without pydantic's "Value error, " before it; one on
    the whole model that starts with a dotted key is placed at that key.
    """
    err = exc.errors()[0]
    parts = [str(p) for p in (*prefix, *err["loc"])]
    kind = err["type"]
    msg = err["msg"]
    if kind == "extra_forbidden":
        msg = "unknown key"
    elif kind == "missing":
        msg = "missing required key"
    elif kind == "value_error":  # a validator of ours: its own words
        msg = str(err.get("ctx", {}).get("error", msg))
        named = _LEADING_KEY.match(msg) if not err["loc"] else None
        if named:  # a check across keys, on the whole model: name the key it starts with
            parts = [*parts, *named.group(1).split(".")]
    elif kind == "finite_number":
        msg = f"must be a finite number (got {echo(err['input'])})"
    elif kind.startswith("usvgnc_"):
        pass  # a validator of ours: its message says it all
    elif kind in _TABLE_ERRORS:
        msg = f"must be a table (got {_what(err.get('input'))})"
    elif kind in _ARRAY_ERRORS:
        msg = f"must be an array (got {_what(err.get('input'))})"
    elif isinstance(err.get("input"), str | int | float | bool) or kind.endswith("_type"):
        msg = f"{msg} (got {_what(err.get('input'))})"
    return err, parts, msg


_LEADING_KEY = re.compile(r"^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)(?= |:|$)")
"""A dotted key at the start of a model-level validator's message."""
_TABLE_ERRORS = ("model_type", "model_attributes_type", "dict_type")
_ARRAY_ERRORS = ("tuple_type", "list_type")


def _what(value) -> str:
    """The value echoed back (:func:`echo`), or what kind of thing it is."""
    if isinstance(value, str | int | float | bool):
        return echo(value)
    if value is None:
        return "nothing"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        return "an array"
    return type(value).__name__


def one_line(source: str, parts: list[str], msg: str) -> str:
    """``SOURCE: dotted.key: problem`` (``(top level)`` for an error without a key), on
    one printable line (:func:`clean`)."""
    key = ".".join(clean(p, 200) for p in parts) or "(top level)"
    return clean(f"{source}: {key}: {msg}")


def nesting_depth(doc, limit: int = MAX_NESTING) -> list[str] | None:
    """The key parts of the first value of ``doc`` nested deeper than ``limit`` tables
    and arrays, or None. Iterative: any depth is safe to check."""
    stack = [(doc, 0, ())]
    while stack:
        value, depth, parts = stack.pop()
        if isinstance(value, Mapping):
            children = ((str(k), v) for k, v in value.items())
        elif isinstance(value, list | tuple):
            children = ((str(i), v) for i, v in enumerate(value))
        else:
            continue
        if depth >= limit:
            return list(parts)
        stack.extend((v, depth + 1, (*parts, k)) for k, v in children)
    return None


def read_text_file(file: str | os.PathLike, encoding: str = "utf-8",
                   max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of a regular file of at most ``max_bytes``.

    Raises
    ------
    FileNotFoundError
        No such file.
    UnreadableFileError
        Anything else that keeps the file from being read as text: a NUL in its name, not
        a regular file (FIFO, device, directory, socket), too large, unreadable, not
        valid ``encoding``. The message says which, without the file's name.
    """
    name = os.fspath(file)
    if isinstance(name, bytes) or "\x00" in name:
        raise UnreadableFileError("the file name contains a NUL byte"
                                  if "\x00" in str(name) else "the file name must be text")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        # Non-blocking open: a FIFO without a writer must not hang the reader; its type
        # is then refused below, before anything is read.
        fd = os.open(name, flags)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise UnreadableFileError(f"cannot read file ({exc.strerror or exc})") from None
    try:
        mode = os.fstat(fd).st_mode
    except OSError as exc:
        os.close(fd)
        raise UnreadableFileError(f"cannot read file ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise UnreadableFileError(f"is {_kind(mode)}, not a regular file")
    with os.fdopen(fd, "rb") as fh:
        try:
            data = fh.read(max_bytes + 1)
        except OSError as exc:
            raise UnreadableFileError(f"cannot read file ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise UnreadableFileError(f"larger than {max_bytes // (1024 * 1024)} MiB")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise UnreadableFileError(f"not a UTF-8 text file (byte {exc.start})") from None


def not_a_regular_file(file: str | os.PathLike) -> str | None:
    """What ``file`` is when it exists and is not a regular file ("a directory", "a FIFO
    (named pipe)", ...), else None (a regular file, or nothing there). Never opens it."""
    try:
        mode = os.stat(file).st_mode
    except (OSError, ValueError):
        return None
    return None if stat.S_ISREG(mode) else _kind(mode)


def _kind(mode: int) -> str:
    for test, what in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return what
    return "a special file"
