"""How PARAM_SET and PARAM_VALUE carry a value in their one float32 field (MAVLink's
parameter protocol, "Parameter Encoding": https://mavlink.io/en/services/parameter.html).

Two encodings exist and a vehicle says which it uses in AUTOPILOT_VERSION's capabilities:
- bytewise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE; PX4, MAVSDK): an integer's bytes
  are copied into the field, so the INT32 value 5 travels as the float whose bit pattern is
  5 (about 7e-45);
- C cast (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST; ArduPilot): every value is cast to
  float, so 5 travels as 5.0.
REAL32 is the float itself in both. A 64-bit type does not fit the field and is refused.
"""

from __future__ import annotations

import struct

from wpt_service.wire.codec import mavlink

#: MAV_PARAM_TYPE -> struct format of its bytes in the field's low bytes (little-endian)
_INTEGER_FORMATS = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}
_FLOATS = (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_REAL64)


def capability(bytewise: bool) -> int:
    """The AUTOPILOT_VERSION capability bit that names the encoding."""
    if bytewise:
        return int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    return int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)


def decode(field: float, param_type: int, bytewise: bool) -> float | None:
    """The value a PARAM_SET's `param_value` carries as `param_type`, or None when the type
    is not one the float field can carry (64-bit integers, an undefined type)."""
    if param_type in _FLOATS:
        return float(field)
    fmt = _INTEGER_FORMATS.get(param_type)
    if fmt is None:
        return None
    if not bytewise:
        return float(field)  # C cast: the integer as a float
    raw = struct.pack("<f", field)
    return float(struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0])
