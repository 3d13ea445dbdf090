"""Which vehicle model a vehicle says it is: the read-only parameter WPT_MODEL of MAVLink's
extended parameter protocol (https://mavlink.io/en/services/parameter_ext.html), whose
values are strings (MAV_PARAM_EXT_TYPE_CUSTOM, up to 128 bytes).

wpt-sim answers PARAM_EXT_REQUEST_READ("WPT_MODEL") and PARAM_EXT_REQUEST_LIST with
PARAM_EXT_VALUE carrying its vehicle file's `name` ("remus100"), under every profile. A
MAVSDK client reads it with `Param(system).get_param_custom("WPT_MODEL")` (MAVSDK 4.1
returns b"remus100"; tests/test_autopilots_live.py). `wpt run` reads it before anything else
is sent, and refuses to fly a model other than the one the vehicle says it is. PX4 and
ArduSub answer no such parameter (their airframe is SYS_AUTOSTART, FRAME_CONFIG: numbers
that name no AUV model), so against them `wpt run` needs `--vehicle`.
"""

from __future__ import annotations

from wpt_service.wire.codec import Message, mavlink

#: the parameter's id (at most 16 characters)
MODEL_PARAM = "WPT_MODEL"
#: bytes a PARAM_EXT_VALUE's value holds
MAX_VALUE_BYTES = 128


def _text(raw: object) -> str:
    data = raw if isinstance(raw, bytes) else str(raw).encode("utf-8", "replace")
    return data.split(b"\0", 1)[0].decode("utf-8", "replace")


def model_request(target: tuple[int, int]) -> Message:
    """PARAM_EXT_REQUEST_READ of WPT_MODEL, by name (param_index -1)."""
    return mavlink.MAVLink_param_ext_request_read_message(
        target[0], target[1], MODEL_PARAM.encode(), -1
    )


def model_value(model: str) -> Message:
    """PARAM_EXT_VALUE: WPT_MODEL is `model` (the only extended parameter: index 0 of 1)."""
    value = model.encode("utf-8")
    if len(value) > MAX_VALUE_BYTES:
        raise ValueError(f"a model name of {len(value)} bytes does not fit {MAX_VALUE_BYTES}")
    return mavlink.MAVLink_param_ext_value_message(
        MODEL_PARAM.encode(), value, mavlink.MAV_PARAM_EXT_TYPE_CUSTOM, 1, 0
    )


def model_refusal(msg: Message) -> Message:
    """PARAM_EXT_ACK to a PARAM_EXT_SET of WPT_MODEL: read-only (PARAM_ACK_FAILED)."""
    return mavlink.MAVLink_param_ext_ack_message(
        MODEL_PARAM.encode(), b"", mavlink.MAV_PARAM_EXT_TYPE_CUSTOM, mavlink.PARAM_ACK_FAILED
    )


def asks_for_model(msg: Message) -> bool:
    """Is `msg` a PARAM_EXT_REQUEST_READ of WPT_MODEL (by name or as index 0), or a
    PARAM_EXT_REQUEST_LIST?"""
    kind = msg.get_type()
    if kind == "PARAM_EXT_REQUEST_LIST":
        return True
    if kind != "PARAM_EXT_REQUEST_READ":
        return False
    if msg.param_index >= 0:
        return msg.param_index == 0
    return _text(msg.param_id) == MODEL_PARAM


def model_of(msg: Message) -> str | None:
    """The model a PARAM_EXT_VALUE says the vehicle is; None for any other message."""
    if msg.get_type() != "PARAM_EXT_VALUE" or _text(msg.param_id) != MODEL_PARAM:
        return None
    if msg.param_type != mavlink.MAV_PARAM_EXT_TYPE_CUSTOM:
        return None
    return _text(msg.param_value) or None
