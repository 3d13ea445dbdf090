"""MAVLink messages as JSON for Foxglove and MCAP: a message's fields as a JSON object, and
the JSON schema of its type, both from pymavlink's own definition of the message (its field
names, C types and array lengths), so every type of every dialect pymavlink knows is covered.

JSON has no NaN or infinity: a float field that holds one is written as null (MAVLink uses
NaN for "not known", e.g. ODOMETRY's covariances)."""

from __future__ import annotations

from typing import Any

#: each MAVLink integer type's range (its C type's), by the name pymavlink gives the type
INTEGER_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
    "uint8_t_mavlink_version": (0, 2**8 - 1),
}
_FLOAT_TYPES = ("float", "double")


def _field_schema(ctype: str, length: int) -> dict[str, Any]:
    if ctype == "char":
        return {"type": "string", "maxLength": max(length, 1)}
    if ctype in _FLOAT_TYPES:
        item: dict[str, Any] = {"type": ["number", "null"]}
    else:
        lo, hi = INTEGER_RANGES[ctype]
        item = {"type": "integer", "minimum": lo, "maximum": hi}
    if length:
        return {"type": "array", "items": item, "minItems": length, "maxItems": length}
    return item


def message_schema(cls: type) -> dict[str, Any]:
    """The JSON schema of a pymavlink message class (MAVLink_<name>_message)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # type: ignore[attr-defined]
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))  # type: ignore[attr-defined]
    props = {name: _field_schema(types[name], lengths[name]) for name in cls.fieldnames}  # type: ignore[attr-defined]
    return {
        "title": f"mavlink.{cls.msgname}",  # type: ignore[attr-defined]
        "type": "object",
        "properties": props,
        "required": list(cls.fieldnames),  # type: ignore[attr-defined]
        "additionalProperties": False,
    }


def _finite(v: float) -> float | None:
    return v if v - v == 0.0 else None  # NaN - NaN and inf - inf are NaN


#: per message class: its field names by how they are written (cached: the converter's hot path)
_PLANS: dict[type, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {}


def _plan(cls: type) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """(fields written as they are, float fields, float array fields) of a message class."""
    plan = _PLANS.get(cls)
    if plan is None:
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # type: ignore[attr-defined]
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))  # type: ignore[attr-defined]
        plain: list[str] = []
        floats: list[str] = []
        arrays: list[str] = []
        for name in cls.fieldnames:  # type: ignore[attr-defined]
            if types[name] in _FLOAT_TYPES:
                (arrays if lengths[name] else floats).append(name)
            else:
                plain.append(name)
        plan = _PLANS[cls] = (tuple(plain), tuple(floats), tuple(arrays))
    return plan


def message_fields(msg: Any) -> dict[str, Any]:
    """A decoded pymavlink message's fields as a JSON-ready dict (message_schema's shape)."""
    plain, floats, arrays = _plan(type(msg))
    out = {name: getattr(msg, name) for name in plain}
    for name in floats:
        out[name] = _finite(getattr(msg, name))
    for name in arrays:
        out[name] = [_finite(x) for x in getattr(msg, name)]
    for name in plain:
        v = out[name]
        if isinstance(v, (bytes, bytearray)):  # a message built here rather than decoded
            out[name] = v.decode("utf-8", "replace") if name == "text" else list(v)
    return out
