"""The viewer's parts without a flight: frames and orientations against scipy, MAVLink as JSON
against its schema for every message pymavlink knows, and FlightView's MCAP read back by the
MCAP project's own reader (tests/mcap_referee.py), message for message."""

from __future__ import annotations

import math
import os
import socket
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.mcap_referee import read_mcap
from wpt_service.core.guidance import Waypoint
from wpt_service.view import topics
from wpt_service.view.cycle import Cycle
from wpt_service.view.errors import ViewError
from wpt_service.view.flight_view import FlightView
from wpt_service.view.geometry import ENU_TO_NED, circle_zone, los_direction, quaternion_from_euler

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega

from wpt_service.view.mavlink_json import message_fields, message_schema

LIMITS = (1500.0, 0.4, 0.4)


@pytest.mark.parametrize(
    "euler", [(0.0, 0.0, 0.0), (0.1, -0.2, 0.3), (-1.0, 1.2, -3.0), (math.pi, 0.5, 2.0)]
)
def test_quaternion_is_the_zyx_rotation_body_to_ned(euler: tuple[float, float, float]) -> None:
    phi, theta, psi = euler
    want = Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat()  # x, y, z, w
    got = np.array(quaternion_from_euler(phi, theta, psi))
    assert min(np.abs(got - want).max(), np.abs(got + want).max()) < 1e-12


def test_map_frame_puts_north_on_y_east_on_x_and_down_below() -> None:
    r = Rotation.from_quat(ENU_TO_NED)  # ned -> map
    assert np.allclose(r.apply([1, 0, 0]), [0, 1, 0])  # north is the map's y
    assert np.allclose(r.apply([0, 1, 0]), [1, 0, 0])  # east is its x
    assert np.allclose(r.apply([0, 0, 1]), [0, 0, -1])  # down is -z: the panel's z is up


def test_los_direction_climbs_for_a_positive_pitch() -> None:
    n, e, d = los_direction(0.3, math.pi / 2)
    assert abs(n) < 1e-12 and e > 0 and d < 0
    assert math.isclose(math.hypot(n, e, d), 1.0)


def test_a_fence_circle_is_a_polygon_on_its_circle() -> None:
    inclusion, ne = circle_zone(True, (10.0, -5.0), 30.0)
    assert inclusion and len(ne) == 48
    assert all(math.isclose(math.hypot(n - 10.0, e + 5.0), 30.0) for n, e in ne)


def test_every_mavlink_message_has_a_valid_json_schema() -> None:
    for cls in ardupilotmega.mavlink_map.values():
        schema = message_schema(cls)
        jsonschema.Draft202012Validator.check_schema(schema)
        assert set(schema["required"]) == set(cls.fieldnames)


def _decoded(msg: object) -> object:
    mav = ardupilotmega.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = msg.pack(mav)  # type: ignore[attr-defined]
    return mav.decode(bytearray(buf))


def test_decoded_messages_validate_against_their_schema_nan_as_null() -> None:
    nan = float("nan")
    odo = _decoded(
        ardupilotmega.MAVLink_odometry_message(
            5, 1, 0, 1.0, 2.0, 3.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [nan] * 21, [nan] * 21, 0, 0, 0
        )
    )
    text = _decoded(ardupilotmega.MAVLink_statustext_message(4, b"depth limit", 0, 0))
    hb = _decoded(ardupilotmega.MAVLink_heartbeat_message(12, 3, 0, 0, 4, 3))
    for msg in (odo, text, hb):
        fields = message_fields(msg)
        jsonschema.validate(fields, message_schema(type(msg)))
    assert message_fields(odo)["pose_covariance"] == [None] * 21
    assert message_fields(text)["text"] == "depth limit"
    wrong = {**message_fields(hb), "type": 300}  # beyond uint8: the schema would catch it
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(wrong, message_schema(type(hb)))


def _cycle(k: int, waypoint: int = 0) -> Cycle:
    t = 100.0 + 0.02 * k
    return Cycle(
        t=t,
        eta=(0.1 * k, 0.05 * k, 5.0, 0.01, -0.02, 0.3),
        waypoint=waypoint,
        u=1.4,
        u_d=1.5,
        actuators=(1200.0, 0.1, -0.05),
        saturated=(False, k % 7 == 0, False),
        w_hat=(1.0, 2.0, 3.0, 0.1, 0.2, 0.3),
        e=40.0 - 0.1 * k,
        theta_d=0.05,
        psi_d=0.4,
        z1=(0.01, 0.02, float("nan")),  # a NaN becomes null, never a bare NaN in the JSON
        z2=(0.0,) * 6,
        v2=0.5,
    )


WAYPOINTS = [Waypoint(50.0, 0.0, 5.0, 4.0, 1.5), Waypoint(50.0, 50.0, 10.0, 4.0, 1.5)]


def test_recording_holds_every_message_logged_each_valid(tmp_path: Path) -> None:
    out = tmp_path / "flight.mcap"
    with FlightView(limits=LIMITS, record=out, origin=(63.44, 10.40)) as view:
        view.note("before the first cycle")
        view.mission((0.0, 0.0, 5.0), WAYPOINTS, [circle_zone(True, (0.0, 0.0), 200.0)], t=100.0)
        for k in range(500):
            view.cycle(_cycle(k, waypoint=0 if k < 250 else 1))
        view.note("way-point 1/2 reached", t=105.0)
        assert not out.exists()  # written under a temporary name until finished
        logged = dict(view.logged)
    counts, messages, stats = read_mcap(out)
    assert dict(counts) == logged  # nothing dropped, nothing extra
    assert stats.message_count == sum(logged.values())
    assert counts[topics.CONTROLLER] == counts[topics.ACTUATORS] == 500  # every cycle
    assert counts[topics.TRANSFORMS] == 501  # map -> ned once, then ned -> vehicle each cycle
    assert counts[topics.POSE] == 100  # at LIVE_HZ (10 Hz) of the 10 s of vehicle time
    assert counts[topics.TRACK] == 5  # a point every 2 s, the track each time
    assert len(messages[topics.TRACK][-1][1].poses) == 5
    # log times are the vehicle's: the cycles' own, from 100 s
    times = [ns for ns, _ in messages[topics.CONTROLLER]]
    assert times[0] == 100_000_000_000 and times == sorted(times)
    first = messages[topics.CONTROLLER][0][1]
    assert first["z1"][2] is None and first["w"] is None
    logs = [m.message for _, m in messages[topics.LOG]]
    assert logs == ["before the first cycle", "way-point 1/2 reached"]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_a_view_that_fails_leaves_no_mcap(tmp_path: Path) -> None:
    out = tmp_path / "flight.mcap"
    with pytest.raises(RuntimeError, match="boom"), FlightView(limits=LIMITS, record=out) as v:
        v.cycle(_cycle(0))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_a_port_in_use_is_one_clear_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ViewError) as err:
            FlightView(limits=LIMITS, server=("127.0.0.1", port))
    assert str(err.value) == (
        f"cannot serve Foxglove on 127.0.0.1:{port}: Failed to bind port: Address already in "
        "use (os error 98)"
    )


def test_an_mcap_that_cannot_be_written_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ViewError, match="cannot write"):
        FlightView(limits=LIMITS, record=tmp_path / "missing" / "flight.mcap")


def test_live_server_is_throttled_on_the_wall_clock() -> None:
    now = [0.0]
    with FlightView(limits=LIMITS, server=("127.0.0.1", 0), clock=lambda: now[0]) as view:
        assert view.port
        sent = 0
        for k in range(1000):  # 1000 cycles within 0.5 s of wall time (lockstep)
            now[0] = k * 0.0005
            if view.due(100.0 + 0.02 * k):
                sent += 1
                view.cycle(_cycle(k))
    assert 4 <= sent <= 6  # LIVE_HZ = 10 over 0.5 s, not 1000


def _tlog(n: int) -> bytes:
    """n records as a .tlog holds them: an 8-byte big-endian time (us), then the frame."""
    import struct

    mav = ardupilotmega.MAVLink(None, srcSystem=1, srcComponent=1)
    out = b""
    for k in range(n):
        msg = ardupilotmega.MAVLink_attitude_message(k, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
        out += struct.pack(">Q", 1_700_000_000_000_000 + 20_000 * k) + msg.pack(mav)
    return out


def test_a_cut_anywhere_in_the_last_record_is_found(tmp_path: Path) -> None:
    from wpt_service.view.errors import ConvertError
    from wpt_service.view.tlog_mcap import convert_tlog

    data = _tlog(20)
    record = len(data) // 20
    src, out = tmp_path / "a.tlog", tmp_path / "a.mcap"
    src.write_bytes(data)
    assert convert_tlog(src, out).messages == 20
    for keep in range(1, record):  # within the time stamp, the header, the payload, the CRC
        src.write_bytes(data[: 19 * record + keep])
        with pytest.raises(ConvertError, match=f"stopped at byte {19 * record} of "):
            convert_tlog(src, tmp_path / "b.mcap")
        assert not (tmp_path / "b.mcap").exists()
        counts, _, _ = read_mcap(tmp_path / "b.partial.mcap")
        assert counts["/mavlink/1/1/ATTITUDE"] == 19


def test_the_shipped_layout_is_the_one_the_code_builds() -> None:
    from wpt_service.view.layout import layout_json

    shipped = Path(__file__).resolve().parent.parent / "docs" / "foxglove" / "wpt.json"
    assert shipped.read_text() == layout_json(), (
        "regenerate: python -m wpt_service.view.layout > docs/foxglove/wpt.json"
    )


def test_the_layout_reads_only_channels_and_fields_there_are() -> None:
    import re

    from wpt_service.view.layout import layout_json

    text = layout_json()
    used = set(re.findall(r'"(/[a-z/]+)(?:\.([A-Za-z_0-9]+))?', text))
    assert used, text
    for topic, field in used:
        assert topic in {topics.TRANSFORMS, topics.POSE, topics.TRACK, topics.FIX,
                         topics.MISSION, topics.LOG, *topics.JSON_SCHEMAS}, topic  # fmt: skip
        if field:
            assert field in topics.JSON_SCHEMAS[topic]["properties"], (topic, field)


@pytest.mark.parametrize(
    ("host", "warns"),
    [("127.0.0.1", False), ("::1", False), ("localhost", False), ("0.0.0.0", True),
     ("192.168.1.20", True), ("vehicle.local", True)],
)  # fmt: skip
def test_a_server_beyond_this_host_is_named_as_such(host: str, warns: bool) -> None:
    from wpt_service.view.flight_view import reach_warning

    warning = reach_warning(host)
    assert (warning is not None) == warns
    if warns:
        assert warning is not None and host in warning and "no authentication" in warning


def test_fuzzed_messages_of_every_handled_type_are_strict_valid_json() -> None:
    """Random and extreme values (NaN, infinities, the integer limits, any text bytes) in every
    message type either side handles: each decoded message's JSON parses as strict JSON and
    validates against its type's schema."""
    import json

    from tests.fuzzing import HANDLED, Fuzzer

    fuzz = Fuzzer(seed=44)
    validators = {}
    for k in range(2000):
        msg = _decoded(fuzz.message(HANDLED[k % len(HANDLED)]))
        cls = type(msg)
        if cls not in validators:
            validators[cls] = jsonschema.Draft202012Validator(message_schema(cls))
        text = json.dumps(message_fields(msg), allow_nan=False)
        validators[cls].validate(json.loads(text))
    assert len(validators) == len(HANDLED)
