"""The channels of a flight, by topic, and the JSON schemas of wpt's own (the rest are
Foxglove's schemas: https://docs.foxglove.dev/docs/visualization/message-schemas).

One list, read by the live server, the MCAP recorder, the shipped layout
(docs/foxglove/wpt.json) and the tests."""

from __future__ import annotations

import json
from typing import Any

#: Foxglove schema topics
TRANSFORMS = "/tf"  # FrameTransform: map -> ned (fixed), ned -> vehicle (the pose)
POSE = "/vehicle/pose"  # PoseInFrame in ned
TRACK = "/vehicle/track"  # PosesInFrame in ned: the track, its newest points (a line)
FIX = "/vehicle/fix"  # LocationFix: the map panel
MISSION = "/mission"  # SceneUpdate: legs, spheres of acceptance, active leg, LOS line, fence
LOG = "/log"  # Log: way-points reached, mode changes, STATUSTEXT, failsafes, the end
#: wpt's JSON topics
CONTROLLER = "/controller"  # wpt.Controller
ACTUATORS = "/actuators"  # wpt.Actuators

_NUMBER = {"type": "number"}
_NUMBER_OR_NULL = {"type": ["number", "null"]}


def _vector(n: int, item: dict[str, Any] = _NUMBER) -> dict[str, Any]:
    return {"type": "array", "items": item, "minItems": n, "maxItems": n}


#: wpt.Controller: the law's state at a control instant. The error variables are the paper's:
#: e (11), z1 = (int u~ dt, theta~, psi~) and z2 = nu - alpha (31), V2 (35); w_hat the
#: adaptive estimate of (40)-(41), w the disturbance itself where the simulator knows it.
CONTROLLER_SCHEMA: dict[str, Any] = {
    "title": "wpt.Controller",
    "type": "object",
    "properties": {
        "t": {**_NUMBER, "description": "vehicle time, s"},
        "waypoint": {"type": "integer", "description": "active way-point, 0-based"},
        "u": {**_NUMBER, "description": "surge speed, m/s"},
        "u_d": {
            **_NUMBER_OR_NULL,
            "description": "desired surge speed, m/s (null: the simulator, which does not know it)",
        },
        "e": {**_NUMBER_OR_NULL, "description": "distance to the active way-point (11), m"},
        "theta_d": {**_NUMBER_OR_NULL, "description": "LOS pitch (15), rad"},
        "psi_d": {**_NUMBER_OR_NULL, "description": "LOS heading (16), rad"},
        "z1": {**_vector(3, _NUMBER_OR_NULL), "description": "(31): int u~ dt, theta~, psi~"},
        "z2": {**_vector(6, _NUMBER_OR_NULL), "description": "(31): nu - alpha"},
        "V2": {**_NUMBER_OR_NULL, "description": "(35)"},
        "w_hat": {
            "oneOf": [_vector(6), {"type": "null"}],
            "description": "(40)-(41): N, N, N, N m, N m, N m (null: the simulator's view)",
        },
        "w": {
            "oneOf": [_vector(6), {"type": "null"}],
            "description": "the true disturbance (the simulator's), or null",
        },
    },
    "required": ["t", "waypoint", "u", "u_d", "w_hat", "w"],
    "additionalProperties": False,
}

#: wpt.Actuators: the commanded (or, from the simulator, actual) actuators and their limits
ACTUATORS_SCHEMA: dict[str, Any] = {
    "title": "wpt.Actuators",
    "type": "object",
    "properties": {
        "t": _NUMBER,
        "rpm": _NUMBER,
        "rudder_rad": _NUMBER,
        "dive_rad": _NUMBER,
        "rpm_max": _NUMBER,
        "rudder_max_rad": _NUMBER,
        "dive_max_rad": _NUMBER,
        "saturated": {
            "type": "object",
            "properties": {k: {"type": "boolean"} for k in ("thrust", "rudder", "dive")},
            "required": ["thrust", "rudder", "dive"],
        },
        "source": {"enum": ["command", "actual"]},
    },
    "required": [
        "t",
        "rpm",
        "rudder_rad",
        "dive_rad",
        "rpm_max",
        "rudder_max_rad",
        "dive_max_rad",
        "source",
    ],
    "additionalProperties": False,
}

JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    CONTROLLER: CONTROLLER_SCHEMA,
    ACTUATORS: ACTUATORS_SCHEMA,
}


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """A JSON schema as an MCAP/WebSocket schema record holds it."""
    return json.dumps(schema, separators=(",", ":")).encode()
