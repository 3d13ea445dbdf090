"""`FlightView`: a flight's channels, served live to Foxglove and/or recorded to MCAP.

The live server and the recording are two Foxglove contexts with the same channels. The
recording takes the transform, controller and actuators of every control cycle on the
vehicle's clock (the rest less often); the live server is throttled on the wall clock
(LIVE_HZ), so a flight in lockstep at 40x real time sends a client no more than a real-time
one. The SDK queues each client's
messages (MESSAGE_BACKLOG, the oldest dropped when full) and sends them on its own threads:
a slow or stalled client never blocks the loop.

The MCAP is written under a temporary name beside the final one and renamed when it is
closed, so a run that dies never leaves a partial MCAP under the final name.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import foxglove
from foxglove import Channel, Context, Schema
from foxglove.channels import (
    FrameTransformChannel,
    LocationFixChannel,
    LogChannel,
    PoseInFrameChannel,
    PosesInFrameChannel,
    SceneUpdateChannel,
)

from wpt_service.view import scene, topics
from wpt_service.view.cycle import Cycle
from wpt_service.view.errors import ViewError, sdk_reason
from wpt_service.view.geometry import nanoseconds

if TYPE_CHECKING:
    from wpt_service.core.guidance import Waypoint

#: a live client gets one batch (transform, controller, actuators; the LOS line every other
#: batch) at most this often (wall clock): each message costs the loop's thread ~20-80 us of
#: CPU in a real-time loop (cold caches after each sleep), so a batch every cycle at 50 Hz
#: would cost the control period far more than the 5 % allowed (docs/foxglove.md)
LIVE_HZ = 10.0
REFRESH_S = 1.0  # the fixed frame, the pose, the mission, the fix and the track (wall)
#: the recording (vehicle time): the transform, controller and actuators every control
#: cycle; the pose as often as the live client's; the LOS line, fix and track less often
RECORD_POSE_PERIOD_S = 1.0 / LIVE_HZ
RECORD_SCENE_PERIOD_S = 0.2  # the LOS line
FIX_PERIOD_S = 0.5  # LocationFix, s
TRACK_PERIOD_S = 2.0  # a point of the track this often (vehicle time)
TRACK_POINTS = 300  # the track's newest points (10 min at TRACK_PERIOD_S)
RECORD_BATCH = 10  # control cycles recorded together (`_flush`)
MESSAGE_BACKLOG = 256  # messages queued per live client before the oldest are dropped
DEFAULT_PORT = 8765  # Foxglove's own default for its WebSocket server
INFO, WARNING, ERROR = 6, 4, 3  # MAV_SEVERITY: the levels of `note`


_ENCODE = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def _log_json(channel: Channel, msg: dict[str, Any], ns: int) -> None:
    """A JSON message, encoded once by one prepared encoder (no NaN: the records hold None
    for those) and handed to the channel's core directly: half the cost of Channel.log's
    json.dumps in a real-time loop, where each call runs with cold caches."""
    channel.base.log(_ENCODE(msg).encode(), ns)


def reach_warning(host: str) -> str | None:
    """The line a live server reachable beyond this host prints at start (None: loopback):
    the Foxglove WebSocket protocol has no authentication here, nor encryption."""
    import ipaddress

    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False  # a host name: it may resolve to anything
    if loopback:
        return None
    return (
        f"the Foxglove server on {host} is reachable beyond this host, with no "
        "authentication and no encryption: anyone who reaches it sees the flight (serve on "
        "127.0.0.1 and use an SSH tunnel; docs/foxglove.md)"
    )


class _Every:
    """Due every `period` s of vehicle time, on a grid from the first time asked (not from
    each firing: the cycles' times are sums of floats, and period after the last would slip
    a cycle each time one fell an ulp short)."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.next = -math.inf

    def __call__(self, t: float) -> bool:
        if t + 1e-6 < self.next:
            return False
        self.next = t + self.period if self.next + self.period <= t else self.next + self.period
        return True


class _Channels:
    """One context's channels (topics.py)."""

    def __init__(self, ctx: Context) -> None:
        self.context = ctx  # held: a context collected closes its channels
        self.tf = FrameTransformChannel(topics.TRANSFORMS, context=ctx)
        self.pose = PoseInFrameChannel(topics.POSE, context=ctx)
        self.track = PosesInFrameChannel(topics.TRACK, context=ctx)
        self.fix = LocationFixChannel(topics.FIX, context=ctx)
        self.mission = SceneUpdateChannel(topics.MISSION, context=ctx)
        self.log = LogChannel(topics.LOG, context=ctx)
        self.json = {
            topic: Channel(
                topic,
                schema=Schema(
                    name=schema["title"], encoding="jsonschema", data=topics.schema_bytes(schema)
                ),
                message_encoding="json",
                context=ctx,
            )
            for topic, schema in topics.JSON_SCHEMAS.items()
        }


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _vector(v: Sequence[float] | None) -> list[float | None] | None:
    return None if v is None else [_finite(x) for x in v]


def controller_record(c: Cycle) -> dict[str, Any]:
    """The wpt.Controller message of a cycle (topics.CONTROLLER_SCHEMA)."""
    rec: dict[str, Any] = {
        "t": c.t,
        "waypoint": c.waypoint,
        "u": c.u,
        "u_d": c.u_d,
        "w_hat": None if c.w_hat is None else [float(x) for x in c.w_hat],
        "w": None if c.w is None else [float(x) for x in c.w],
    }
    for key, value in (("e", c.e), ("theta_d", c.theta_d), ("psi_d", c.psi_d), ("V2", c.v2)):
        if value is not None:
            rec[key] = _finite(value)
    for key, vec in (("z1", c.z1), ("z2", c.z2)):
        if vec is not None:
            rec[key] = _vector(vec)
    return rec


def actuators_record(c: Cycle, limits: tuple[float, float, float]) -> dict[str, Any]:
    """The wpt.Actuators message of a cycle; limits: rpm, rudder and dive-plane maxima."""
    rpm, rudder, dive = c.actuators
    rec: dict[str, Any] = {
        "t": c.t,
        "rpm": float(rpm),
        "rudder_rad": float(rudder),
        "dive_rad": float(dive),
        "rpm_max": limits[0],
        "rudder_max_rad": limits[1],
        "dive_max_rad": limits[2],
        "source": c.source,
    }
    if c.saturated is not None:
        names = ("thrust", "rudder", "dive")
        rec["saturated"] = dict(zip(names, map(bool, c.saturated), strict=True))
    return rec


class FlightView:
    """The channels of one flight, to a live Foxglove server (`server`: host, port) and/or an
    MCAP file (`record`). A context manager: leaving it stops the server and finishes the file.

    `mission()` once the flight's way-points are known; `cycle()` at each control instant
    (cheap when nothing is due: `due()`); `note()` for each line of the flight's log."""

    def __init__(
        self,
        *,
        limits: tuple[float, float, float],
        server: tuple[str, int] | None = None,
        record: str | Path | None = None,
        name: str = "wpt",
        origin: tuple[float, float] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.limits = limits
        self.origin = origin
        self.clock = clock
        #: the vehicle's clock, s, for a note before the first cycle (None: not known yet)
        self.vehicle_time: Callable[[], float | None] = lambda: None
        self.logged: Counter[str] = Counter()  # messages logged to the recording, by topic
        self._server: foxglove.WebSocketServer | None = None
        self._writer: foxglove.MCAPWriter | None = None
        self._final: Path | None = None
        self._part: Path | None = None
        self.live: _Channels | None = None
        self.rec: _Channels | None = None
        self._start: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._waypoints: tuple[Waypoint, ...] = ()
        self._fence: list[tuple[bool, list[tuple[float, float]]]] = []
        self._active = -1
        self._t = 0.0  # the newest vehicle time seen
        self._next_live = 0.0  # wall clock
        self._batches = 0  # live batches sent
        self._live_active = -1  # the active way-point the live client was last shown
        self._pending: list[Cycle] = []  # cycles not yet recorded (RECORD_BATCH)
        self._next_refresh = 0.0
        #: vehicle-time schedules (`_Every`)
        self._fix_due = _Every(FIX_PERIOD_S)
        self._rec_scene_due = _Every(RECORD_SCENE_PERIOD_S)
        self._rec_pose_due = _Every(RECORD_POSE_PERIOD_S)
        self._track_due = _Every(TRACK_PERIOD_S)
        self._track: deque[Any] = deque(maxlen=TRACK_POINTS)  # scene.track_point's
        self._parts: tuple[int, scene.MissionParts] | None = None  # (active, its parts)
        try:
            if record is not None:
                self._open_record(Path(record))
            if server is not None:
                self._open_server(name, server)
        except BaseException:
            self.close(keep=False)
            raise

    # --------------------------------------------------------------------------- sinks

    def _open_record(self, path: Path) -> None:
        ctx = Context()
        self.rec = _Channels(ctx)
        self._final = path
        self._part = path.with_name(f".{path.name}.{os.getpid()}.part")
        options = foxglove.mcap.MCAPWriteOptions(compression_threads=0)
        try:
            self._writer = foxglove.open_mcap(
                self._part, allow_overwrite=True, context=ctx, writer_options=options
            )
        except Exception as exc:  # the SDK's FoxgloveError is a RuntimeError
            raise ViewError(f"{path}: cannot write: {sdk_reason(exc)}") from None

    def _open_server(self, name: str, where: tuple[str, int]) -> None:
        host, port = where
        ctx = Context()
        self.live = _Channels(ctx)
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=port, context=ctx, message_backlog_size=MESSAGE_BACKLOG
            )
        except Exception as exc:
            raise ViewError(f"cannot serve Foxglove on {host}:{port}: {sdk_reason(exc)}") from None

    @property
    def port(self) -> int | None:
        """The live server's port (the one asked for, or the system's choice for 0)."""
        return None if self._server is None else self._server.port

    def close(self, keep: bool = True) -> None:
        """Stop the server; finish the MCAP and give it its final name (`keep`), or remove it."""
        if self.rec is not None and self._pending:
            self._flush()
        if self._server is not None:
            self._server.stop()
            self._server = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            assert self._part is not None and self._final is not None
            if keep:
                os.replace(self._part, self._final)
            else:
                self._part.unlink(missing_ok=True)

    def __enter__(self) -> FlightView:
        return self

    def __exit__(self, kind: object, exc: object, tb: object) -> None:
        self.close(keep=kind is None or kind is KeyboardInterrupt)

    # --------------------------------------------------------------------------- logging

    def _record(self, channel: Any, topic: str, msg: Any, t: float) -> None:
        if isinstance(msg, dict):
            _log_json(channel, msg, nanoseconds(t))
        else:
            channel.log(msg, log_time=nanoseconds(t))
        self.logged[topic] += 1

    def mission(
        self,
        start: Sequence[float],
        waypoints: Sequence[Waypoint],
        fence: Sequence[tuple[bool, Sequence[tuple[float, float]]]] = (),
        origin: tuple[float, float] | None = None,
        t: float = 0.0,
    ) -> None:
        """The flight's mission: from `start` (n, e, d) through `waypoints`, within `fence`
        (zones as (inclusion, [(n, e), ...]); circles by geometry.circle_zone), about `origin`."""
        if self.rec is not None and self._pending:
            self._flush()  # the cycles of the mission before
        self._start = (float(start[0]), float(start[1]), float(start[2]))
        self._waypoints = tuple(waypoints)
        self._fence = [(inc, list(ne)) for inc, ne in fence]
        self.origin = origin if origin is not None else self.origin
        self._t = max(self._t, t)
        self._active = self._live_active = -1
        self._parts = None
        if self.rec is not None:
            self._record(self.rec.tf, topics.TRANSFORMS, scene.map_transform(t), t)
        self._next_refresh = 0.0  # the live client gets it at once

    def _scene(self, t: float, active: int) -> Any:
        """The mission at time t, its parts built once per active way-point."""
        if self._parts is None or self._parts[0] != active:
            parts = scene.mission_parts(self._start, self._waypoints, active, self._fence)
            self._parts = (active, parts)
        return scene.mission_scene(t, self._parts[1])

    def due(self, t: float) -> bool:
        """Whether a cycle at vehicle time `t` would publish anything (the caller can skip
        building its `Cycle` when not)."""
        return self.rec is not None or (self.live is not None and self.clock() >= self._next_live)

    def cycle(self, c: Cycle) -> None:
        """One control instant: to the recording every time (in batches of RECORD_BATCH), to
        the live client as throttled."""
        self._t = c.t
        if self.rec is not None:
            self._pending.append(c)
            if len(self._pending) >= RECORD_BATCH:
                self._flush()
        else:
            self._advance(c)
        if self.live is not None:
            changed = c.waypoint != self._live_active
            self._live_active = c.waypoint
            self._to_live(self.live, c, changed)

    def _advance(self, c: Cycle) -> tuple[bool, bool]:
        """The mission's progress and the track at cycle c: (the active way-point changed, a
        point added to the track)."""
        changed = c.waypoint != self._active
        self._active = c.waypoint
        tracked = self._track_due(c.t)
        if tracked:
            self._track.append(scene.track_point(c.eta))
        return changed, tracked

    def _flush(self) -> None:
        """The recording's pending cycles, in order: logged together, the loop's caches warm
        for all but the first (in a real-time loop a batch of ten costs ~40 % of ten logged
        one per cycle)."""
        assert self.rec is not None
        for c in self._pending:
            changed, tracked = self._advance(c)
            self._to_record(self.rec, c, changed, tracked)
        self._pending.clear()

    def _to_record(self, ch: _Channels, c: Cycle, changed: bool, tracked: bool) -> None:
        t = c.t
        self._record(ch.tf, topics.TRANSFORMS, scene.body_transform(t, c.eta), t)
        self._record(ch.json[topics.CONTROLLER], topics.CONTROLLER, controller_record(c), t)
        self._record(
            ch.json[topics.ACTUATORS], topics.ACTUATORS, actuators_record(c, self.limits), t
        )
        if self._rec_pose_due(t):
            self._record(ch.pose, topics.POSE, scene.pose(t, c.eta), t)
        if changed and self._waypoints:
            self._record(ch.mission, topics.MISSION, self._scene(t, c.waypoint), t)
        if self._has_los(c) and self._rec_scene_due(t):
            self._record(ch.mission, topics.MISSION, self._los(c), t)
        if self.origin is not None and self._fix_due(t):
            self._record(ch.fix, topics.FIX, self._fix(c), t)
        if tracked:
            self._record(ch.track, topics.TRACK, scene.track(t, self._track), t)

    def _to_live(self, ch: _Channels, c: Cycle, changed: bool) -> None:
        now, t, ns = self.clock(), c.t, nanoseconds(c.t)
        if now >= self._next_refresh or changed:
            self._next_refresh = now + REFRESH_S
            ch.tf.log(scene.map_transform(t), log_time=ns)
            ch.pose.log(scene.pose(t, c.eta), log_time=ns)
            if self._waypoints:
                ch.mission.log(self._scene(t, c.waypoint), log_time=ns)
            if self.origin is not None:
                ch.fix.log(self._fix(c), log_time=ns)
            if self._track:
                ch.track.log(scene.track(t, self._track), log_time=ns)
        if now >= self._next_live:
            self._next_live = now + 1.0 / LIVE_HZ
            self._batches += 1
            ch.tf.log(scene.body_transform(t, c.eta), log_time=ns)
            _log_json(ch.json[topics.CONTROLLER], controller_record(c), ns)
            _log_json(ch.json[topics.ACTUATORS], actuators_record(c, self.limits), ns)
            if self._batches % 2 == 0 and self._has_los(c):  # the LOS line at half the rate
                ch.mission.log(self._los(c), log_time=ns)

    @staticmethod
    def _has_los(c: Cycle) -> bool:
        return c.theta_d is not None and c.psi_d is not None and c.e is not None

    @staticmethod
    def _los(c: Cycle) -> Any:
        assert c.theta_d is not None and c.psi_d is not None and c.e is not None
        return scene.los_scene(c.t, c.eta, c.theta_d, c.psi_d, c.e)

    def _fix(self, c: Cycle) -> Any:
        from wpt_service.wire.geodesy import from_ned

        assert self.origin is not None
        lat, lon, _ = from_ned(c.eta[0], c.eta[1], c.eta[2], self.origin)
        return scene.fix(c.t, lat, lon, c.eta[2], c.eta[5])

    def note(
        self, text: str, severity: int = INFO, t: float | None = None, name: str = "wpt"
    ) -> None:
        """A line of the flight's log at vehicle time `t` (default: the newest seen); its
        severity as MAVLink's MAV_SEVERITY (0 emergency .. 7 debug)."""
        if t is None:
            t = self._t if self._t > 0.0 else (self.vehicle_time() or 0.0)
        msg = scene.log(t, text, scene.SEVERITY_LEVEL[max(0, min(severity, 7))], name)
        if self.rec is not None:
            self._record(self.rec.log, topics.LOG, msg, t)
        if self.live is not None:
            self.live.log.log(msg, log_time=nanoseconds(t))

    def tee(self, out: Callable[[str], None]) -> Callable[[str], None]:
        """`out`, each line also noted in the flight's log."""

        def both(line: str) -> None:
            out(line)
            self.note(line)

        return both
