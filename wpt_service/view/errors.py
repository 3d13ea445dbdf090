"""The viewer's errors (no Foxglove import: every command's error path reads them)."""

from __future__ import annotations


class ViewError(RuntimeError):
    """A viewer or a recording that cannot start or finish (a port in use, an output that
    cannot be written): the message is one line that names it."""


class ConvertError(ValueError):
    """A .tlog that converted only in part, or not at all: the message names the file, where
    reading stopped and what was written."""


def sdk_reason(exc: BaseException) -> str:
    """The Foxglove SDK's error as a reason: its text without the "FoxgloveError: " prefix."""
    return str(exc).removeprefix("FoxgloveError: ")
