"""Flat rows of named fields (the compiled loops' state, record and plant vectors): each
field's offset derives from the list of fields and their widths, never counted by hand."""

from __future__ import annotations

from collections.abc import Sequence


def layout(fields: Sequence[tuple[str, int]], start: int = 0) -> tuple[dict[str, int], int]:
    """(each field's first index, the index after the last field) of a row holding `fields`
    (name, width) in order from index `start`."""
    offsets: dict[str, int] = {}
    at = start
    for name, width in fields:
        if name in offsets or width < 1:
            raise ValueError(f"field {name!r}: a second time, or a width below 1 ({width})")
        offsets[name] = at
        at += width
    return offsets, at
