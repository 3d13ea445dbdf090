"""The one guard at the door of every file a user gives: vehicle, configuration, sweep spec,
resume file, fleet file, .plan and WPL all pass through it before their own checks.

It refuses, in one line naming the file (and the key or line where there is one):
- a path that is not a regular file (a directory, a FIFO, a device such as /dev/zero, a
  socket), before it is opened, so nothing blocks or reads without end;
- a file larger than its kind's limit (each reader states its own);
- bytes that are not UTF-8 (a byte-order mark is allowed);
- TOML or JSON that does not parse, with its line;
- a document nested deeper than MAX_DEPTH;
- an integer beyond MAX_INTEGER (or beyond Python's 4300-digit conversion limit) and a float
  that is not finite (TOML's inf and nan, JSON's Infinity, NaN and 1e999), with the key path.

What each key means, and its range, is the reader's: this module knows only documents. It
raises the reader's own error class, so each command's exit-2 path stays as it is.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Deepest nesting any of our formats needs is 5 (a .plan's complex item's polygon of
#: points); 32 leaves room for what other tools write and refuses a 600-deep bomb.
MAX_DEPTH = 32
#: The widest integer a file of ours can mean is MAVLink's 64-bit one (a sysid, a seed).
MAX_INTEGER = 2**64 - 1
#: The size limit of a settings file (vehicle, configuration, sweep spec, fleet): 1 MiB, some
#: hundred times the largest we ship. Mission and resume files state their own.
DEFAULT_MAX_BYTES = 1024 * 1024


class InputFileError(ValueError):
    """A file that cannot be read as a document (the reader's error classes are raised)."""


def path_problem(path: Path) -> str | None:
    """Why `path` cannot be read as a file (no such file, a directory, a FIFO, a device),
    or None for a regular file (a symlink to one included). Nothing is opened."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "no such file"
    except OSError as exc:
        return f"cannot read: {exc.strerror or exc}"
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    kind = (
        "a FIFO"
        if stat.S_ISFIFO(mode)
        else "a device"
        if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
        else "a socket"
        if stat.S_ISSOCK(mode)
        else "not a regular file"
    )
    return f"is {kind}, not a regular file"


def readable_problem(path: Path) -> str | None:
    """`path_problem`, or why the file cannot be opened for reading; None if it can."""
    problem = path_problem(path)  # pymavlink would take any other name for a serial port
    if problem is not None:
        return problem
    try:
        with path.open("rb"):
            pass
    except OSError as exc:
        return f"cannot read: {exc.strerror or exc}"
    return None


def read_bytes(
    path: Path,
    what: str,
    max_bytes: int = DEFAULT_MAX_BYTES,
    error: type[Exception] = InputFileError,
) -> bytes:
    """The file's bytes, at most `max_bytes` of them, from a regular file only."""
    problem = path_problem(path)
    if problem is not None:
        raise error(f"{path}: {problem} (expected {what})")
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"{path}: larger than {_size(max_bytes)}: too large for {what}")
    return data


def read_text(
    path: Path,
    what: str,
    max_bytes: int = DEFAULT_MAX_BYTES,
    error: type[Exception] = InputFileError,
) -> str:
    """The file as UTF-8 text (a byte-order mark allowed)."""
    return _decode(read_bytes(path, what, max_bytes, error), path, what, error)


def _decode(data: bytes, path: Path, what: str, error: type[Exception]) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise error(
            f"{path}: line {line}: byte {exc.start} is not UTF-8 (expected {what}, UTF-8 text)"
        ) from None


def parse_toml(text: str, where: str, error: type[Exception] = InputFileError) -> dict[str, Any]:
    """TOML text as a checked document (check_document)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{where}: nested too deeply (at most {MAX_DEPTH} levels)") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise error(f"{where}: {_number_problem(exc)}") from None
    check_document(doc, where, error)
    return doc


def parse_json(
    text: str,
    where: str,
    error: type[Exception] = InputFileError,
    lines: bool = True,
    name_path: Callable[[str], str] | None = None,
) -> Any:
    """JSON text as a checked document (check_document, `name_path` naming a key path as the
    file's users know it). A syntax error names its line, or, with `lines` False (the text is
    one line of a file, which `where` names), its column."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        if lines:
            raise error(f"{where}: line {exc.lineno}: not valid JSON: {exc.msg}") from None
        # one line of a file (a sweep record): `where` names it; the column says where in it
        raise error(f"{where}: not valid JSON: {exc.msg} (column {exc.colno})") from None
    except RecursionError:
        raise error(f"{where}: nested too deeply (at most {MAX_DEPTH} levels)") from None
    except ValueError as exc:
        raise error(f"{where}: {_number_problem(exc)}") from None
    check_document(doc, where, error, name_path)
    return doc


def read_toml(
    path: Path,
    what: str,
    max_bytes: int = DEFAULT_MAX_BYTES,
    error: type[Exception] = InputFileError,
) -> tuple[bytes, dict[str, Any]]:
    """A TOML file's bytes (for a digest) and its checked document."""
    raw = read_bytes(path, what, max_bytes, error)
    return raw, parse_toml(_decode(raw, path, what, error), str(path), error)


def read_json(
    path: Path,
    what: str,
    max_bytes: int = DEFAULT_MAX_BYTES,
    error: type[Exception] = InputFileError,
) -> Any:
    """A JSON file's checked document."""
    return parse_json(read_text(path, what, max_bytes, error), str(path), error)


def check_document(
    doc: Any,
    where: str,
    error: type[Exception] = InputFileError,
    name_path: Callable[[str], str] | None = None,
) -> None:
    """Refuse nesting beyond MAX_DEPTH, integers beyond MAX_INTEGER and non-finite floats,
    naming the key path (walked without recursion; `name_path` names it for the file's users,
    e.g. "mission item 3, param5 (latitude)" for a .plan's "mission.items[2].params[4]")."""
    name = name_path or short_path
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]
    while stack:
        value, at, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise error(f"{where}: {name(at)}: nested more than {MAX_DEPTH} deep")
        if isinstance(value, dict):
            for k, v in value.items():
                stack.append((v, f"{at}.{k}" if at else str(k), depth + 1))
        elif isinstance(value, list):
            for i, v in enumerate(value):
                stack.append((v, f"{at}[{i}]", depth + 1))
        elif isinstance(value, bool):
            continue
        elif isinstance(value, int) and abs(value) > MAX_INTEGER:
            raise error(
                f"{where}: {name(at)}: an integer of {len(str(abs(value)))} digits "
                "is out of range (at most 2^64 - 1)"
            )
        elif isinstance(value, float) and not math.isfinite(value):
            raise error(f"{where}: {name(at)}: {value!r} is not a finite number")


def short_path(at: str) -> str:
    """A key path for a message: the document, or the path's first 60 characters."""
    if not at:
        return "the document"
    return at if len(at) <= 60 else at[:57] + "..."


def _number_problem(exc: ValueError) -> str:
    text = str(exc)
    if "digits" in text:
        return "an integer of more than 4300 digits is out of range"
    return text[:100]


def _size(n: int) -> str:
    return f"{n / 1024 / 1024:g} MiB" if n >= 1024 * 1024 else f"{n} bytes"
