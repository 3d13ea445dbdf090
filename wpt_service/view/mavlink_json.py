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


def _fields(cls: type) -> list[tuple[str, str, int]]:
    """A pymavlink message class's fields: (name, C type, array length or 0), in its order."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # type: ignore[attr-defined]
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))  # type: ignore[attr-defined]
    return [(name, types[name], lengths[name]) for name in cls.fieldnames]  # type: ignore[attr-defined]


def message_schema(cls: type) -> dict[str, Any]:
    """The JSON schema of a pymavlink message class (MAVLink_<name>_message)."""
    fields = _fields(cls)
    return {
        "title": f"mavlink.{cls.msgname}",  # type: ignore[attr-defined]
        "type": "object",
        "properties": {name: _field_schema(ctype, n) for name, ctype, n in fields},
        "required": [name for name, _, _ in fields],
        "additionalProperties": False,
    }


def _finite(v: float) -> float | None:
    return v if v - v == 0.0 else None  # NaN - NaN and inf - inf are NaN


#: per message class, its field names by how they are written: (as they are, text, floats,
#: float arrays); cached, the converter's hot path
_Plan = tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...], tuple[str, ...]]
_PLANS: dict[type, _Plan] = {}


def _plan(cls: type) -> _Plan:
    plan = _PLANS.get(cls)
    if plan is None:
        parts: tuple[list[str], list[str], list[str], list[str]] = ([], [], [], [])
        for name, ctype, n in _fields(cls):
            kind = 1 if ctype == "char" else (3 if n else 2) if ctype in _FLOAT_TYPES else 0
            parts[kind].append(name)
        plan = _PLANS[cls] = (tuple(parts[0]), tuple(parts[1]), tuple(parts[2]), tuple(parts[3]))
    return plan


def message_fields(msg: Any) -> dict[str, Any]:
    """A decoded pymavlink message's fields as a JSON-ready dict (message_schema's shape)."""
    plain, texts, floats, arrays = _plan(type(msg))
    out = {name: getattr(msg, name) for name in plain}
    for name in texts:
        v = getattr(msg, name)  # a str when decoded; bytes in a message built here
        out[name] = v.decode("utf-8", "replace") if isinstance(v, (bytes, bytearray)) else v
    for name in floats:
        out[name] = _finite(getattr(msg, name))
    for name in arrays:
        out[name] = [_finite(x) for x in getattr(msg, name)]
    return out
