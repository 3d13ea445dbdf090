"""The simulated vehicle's tunables and the parameter protocol over them
(https://mavlink.io/en/services/parameter.html): PARAM_REQUEST_LIST, _READ and _SET; and
the one extended parameter, WPT_MODEL, the vehicle's model (wpt_service.wire.vehicle_model)."""

from __future__ import annotations

import math
from collections.abc import Callable

from sim_vehicle.streams import DEFAULT_INTERVALS
from wpt_service.wire import param_encoding
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.vehicle_model import asks_for_model, model_refusal, model_value

SETPOINT_TIMEOUT_S = 1.0  # s of vehicle time, as PX4's offboard loss timeout COM_OF_LOSS_T

#: Stream-rate parameters: name -> (stream, maximum rate in Hz); 0 Hz switches it off
STREAM_PARAMS = {
    "SR_ATTITUDE": ("ATTITUDE", 100.0),
    "SR_LOCAL_POS": ("LOCAL_POSITION_NED", 100.0),
    "SR_GLOBAL_POS": ("GLOBAL_POSITION_INT", 100.0),
    "SR_ACTUATORS": ("ACTUATOR_CONTROL_TARGET", 100.0),
    "SR_SYS_STATUS": ("SYS_STATUS", 10.0),
}
#: The vehicle's tunables (PARAM_* protocol): name -> (default, min, max, meaning). Float32.
PARAMS = {
    "FS_SETPOINT_T": (SETPOINT_TIMEOUT_S, 0.2, 10.0, "s without a setpoint in OFFBOARD: FAILSAFE"),
    **{
        name: (1 / DEFAULT_INTERVALS[stream], 0.0, hi, f"Hz, {stream} (0: off)")
        for name, (stream, hi) in STREAM_PARAMS.items()
    },
}


def _param_name(raw: object) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\0")[0]


class ParamTable:
    """The values of PARAMS, answered and set as the parameter protocol says. `on_set` is
    called with a parameter's name after a PARAM_SET changed it, `on_refused` after a
    PARAM_SET was refused (out of range, or not finite). `model` is what WPT_MODEL says."""

    def __init__(
        self,
        bytewise: bool,
        on_set: Callable[[str], None],
        on_refused: Callable[[], None],
        model: str,
    ) -> None:
        self.values: dict[str, float] = {k: v[0] for k, v in PARAMS.items()}
        self.model = model
        self.bytewise = bytewise  # the autopilot's PARAM_VALUE encoding (param_encoding)
        self.on_set, self.on_refused = on_set, on_refused

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def __setitem__(self, name: str, value: float) -> None:
        self.values[name] = value

    def value_message(self, name: str) -> Message:
        return mavlink.MAVLink_param_value_message(
            name.encode(),
            float(self.values[name]),
            mavlink.MAV_PARAM_TYPE_REAL32,
            len(PARAMS),
            list(PARAMS).index(name),
        )

    def handle(self, msg: Message) -> list[Message]:
        """A PARAM_* message addressed to the vehicle. A SET out of range or of an unknown name
        is answered with the value that stands, as the protocol has no error message."""
        kind = msg.get_type()
        if asks_for_model(msg):
            return [model_value(self.model)]
        if kind == "PARAM_EXT_SET":
            self.on_refused()
            return [model_refusal(msg)]
        if kind == "PARAM_REQUEST_LIST":
            return [self.value_message(name) for name in PARAMS]
        name = _param_name(msg.param_id)
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                if msg.param_index >= len(PARAMS):
                    return []
                name = list(PARAMS)[msg.param_index]
            return [self.value_message(name)] if name in PARAMS else []
        if kind == "PARAM_SET" and name in PARAMS:
            _, lo, hi, _ = PARAMS[name]
            # the value as its param_type says, in this autopilot's encoding (an integer
            # type sets the REAL32 parameter to that integer)
            v = param_encoding.decode(msg.param_value, msg.param_type, self.bytewise)
            if v is not None and math.isfinite(v) and lo <= v <= hi:
                self.values[name] = v
                self.on_set(name)
            else:
                self.on_refused()
            return [self.value_message(name)]
        return []
