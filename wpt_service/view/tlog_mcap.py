"""`wpt log convert`: a .tlog (ours, MAVProxy's, QGroundControl's) to MCAP for Foxglove.

A .tlog is a sequence of records: an 8-byte big-endian time of receipt (us since the epoch)
and one MAVLink frame. pymavlink decodes every frame (its parser, the ardupilotmega dialect,
which holds common; the records read as mavutil's mavlogfile reads them, TlogRecords); the
Foxglove SDK writes the MCAP. The standard messages become Foxglove
schemas, and every other message stays as JSON on /mavlink/SYS/COMP/NAME (lossless; its
schema from pymavlink's definition, mavlink_json.py). `all_json` writes the standard ones as
JSON too (their every field, e.g. ODOMETRY's covariances).

    GLOBAL_POSITION_INT  -> LocationFix     /vehicle/SYS/fix
    GPS_RAW_INT          -> LocationFix     /vehicle/SYS/gps
    ODOMETRY             -> Odometry, PoseInFrame, FrameTransform ned -> vehicle_SYS
    STATUSTEXT           -> Log             /log
    LOCAL_POSITION_NED   -> PoseInFrame, FrameTransform (with the newest ATTITUDE; when
                            the system sends no ODOMETRY); both stay as JSON too

Every message's log time is its record's time of receipt, so a log from any vehicle and any
recorder reads on one timeline.

A damaged .tlog (bytes that are no MAVLink, a last record cut short) converts as far as it
can be read; the MCAP is then written as NAME.partial.mcap, never under the name asked for,
and ConvertError says where reading stopped.
"""

from __future__ import annotations

import json
import math
import os
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported

import foxglove
from foxglove import channels as fox_channels
from foxglove.messages import Odometry, Pose, Quaternion, Vector3

from wpt_service.core.input_file import readable_problem
from wpt_service.view import scene
from wpt_service.view.errors import ConvertError, sdk_reason
from wpt_service.view.geometry import NED_FRAME, nanoseconds
from wpt_service.view.mavlink_json import message_fields, message_schema
from wpt_service.view.topics import schema_bytes

#: the messages written in a Foxglove schema of their own (not as JSON, unless all_json)
IN_SCHEMAS = frozenset({"GLOBAL_POSITION_INT", "GPS_RAW_INT", "ODOMETRY", "STATUSTEXT"})


@dataclass(frozen=True)
class Conversion:
    """What a conversion read and wrote."""

    source: Path
    output: Path  # the MCAP written (NAME.partial.mcap for a damaged .tlog)
    messages: int  # MAVLink messages converted
    written: int  # MCAP messages written (JSON and Foxglove schemas)
    by_type: dict[str, int]
    bytes_read: int
    size: int
    bad_bytes: int  # bytes that were no MAVLink frame, skipped
    first_bad_at: int | None  # the offset of the first of them
    truncated_at: int | None  # the offset of a last record cut short

    @property
    def damaged(self) -> bool:
        return self.bad_bytes > 0 or self.truncated_at is not None

    def damage(self) -> str:
        """Where reading stopped or skipped, in a sentence ('' if nowhere)."""
        parts = []
        if self.bad_bytes:
            parts.append(
                f"{self.bad_bytes} bytes that are no MAVLink frame skipped (the first at byte "
                f"{self.first_bad_at})"
            )
        if self.truncated_at is not None:
            parts.append(
                f"stopped at byte {self.truncated_at} of {self.size}: the last record is cut short"
            )
        return "; ".join(parts)


class _Writer:
    """The MCAP's channels, made as their topics first appear."""

    def __init__(self, path: Path) -> None:
        self.context = foxglove.Context()
        options = foxglove.mcap.MCAPWriteOptions(compression_threads=0)
        self.writer = foxglove.open_mcap(
            path, allow_overwrite=True, context=self.context, writer_options=options
        )
        self.channels: dict[str, Any] = {}
        self.written = 0

    def json_channel(self, topic: str, cls: type) -> Any:
        ch = self.channels.get(topic)
        if ch is None:
            schema = message_schema(cls)
            ch = self.channels[topic] = foxglove.Channel(
                topic,
                schema=foxglove.Schema(
                    name=schema["title"], encoding="jsonschema", data=schema_bytes(schema)
                ),
                message_encoding="json",
                context=self.context,
            )
        return ch

    def channel(self, topic: str, kind: Any) -> Any:
        ch = self.channels.get(topic)
        if ch is None:
            ch = self.channels[topic] = kind(topic, context=self.context)
        return ch

    def close(self) -> None:
        self.writer.close()


class _Foxglove:
    """The standard messages as Foxglove schemas (the module's table)."""

    def __init__(self, out: _Writer) -> None:
        self.out, self.ch = out, fox_channels
        self.attitude: dict[int, tuple[float, float, float]] = {}
        self.odometry: set[int] = set()  # systems that send ODOMETRY

    def convert(self, msg: Any, kind: str, sysid: int, ns: int, t: float) -> None:
        if kind == "GLOBAL_POSITION_INT":
            heading = math.radians(msg.hdg / 100.0) if msg.hdg != 65535 else 0.0
            fix = scene.fix(t, msg.lat * 1e-7, msg.lon * 1e-7, -msg.relative_alt * 1e-3, heading)
            self._log(f"/vehicle/{sysid}/fix", self.ch.LocationFixChannel, fix, ns)
        elif kind == "GPS_RAW_INT" and msg.fix_type >= 2:
            heading = math.radians(msg.cog / 100.0) if msg.cog != 65535 else 0.0
            fix = scene.fix(t, msg.lat * 1e-7, msg.lon * 1e-7, -msg.alt * 1e-3, heading)
            self._log(f"/vehicle/{sysid}/gps", self.ch.LocationFixChannel, fix, ns)
        elif kind == "ATTITUDE":
            self.attitude[sysid] = (msg.roll, msg.pitch, msg.yaw)
        elif kind == "ODOMETRY":
            self.odometry.add(sysid)
            self._odometry(msg, sysid, ns, t)
        elif kind == "LOCAL_POSITION_NED" and sysid not in self.odometry:
            att = self.attitude.get(sysid)
            if att is not None:
                self._pose(sysid, (msg.x, msg.y, msg.z, *att), ns, t)
        elif kind == "STATUSTEXT":
            level = scene.SEVERITY_LEVEL[min(msg.severity, 7)]
            name = f"{sysid}/{msg.get_srcComponent()}"
            self._log("/log", self.ch.LogChannel, scene.log(t, msg.text, level, name), ns)

    def _log(self, topic: str, kind: Any, message: Any, ns: int) -> None:
        self.out.channel(topic, kind).log(message, log_time=ns)
        self.out.written += 1

    def _pose(self, sysid: int, eta: tuple[float, ...], ns: int, t: float) -> None:
        if not all(math.isfinite(x) for x in eta):
            return
        tf = scene.body_transform(t, eta, f"vehicle_{sysid}")
        self._log("/tf", self.ch.FrameTransformChannel, tf, ns)
        self._log(f"/vehicle/{sysid}/pose", self.ch.PoseInFrameChannel, scene.pose(t, eta), ns)

    def _odometry(self, msg: Any, sysid: int, ns: int, t: float) -> None:
        w, x, y, z = msg.q
        if not all(math.isfinite(v) for v in (w, x, y, z, msg.x, msg.y, msg.z)):
            return
        odo = Odometry(
            timestamp=scene.stamp(t),
            frame_id=NED_FRAME,
            body_frame_id=f"vehicle_{sysid}",
            pose=Pose(
                position=Vector3(x=msg.x, y=msg.y, z=msg.z),
                orientation=Quaternion(x=x, y=y, z=z, w=w),
            ),
            linear_velocity=Vector3(x=_f(msg.vx), y=_f(msg.vy), z=_f(msg.vz)),
            angular_velocity=Vector3(x=_f(msg.rollspeed), y=_f(msg.pitchspeed), z=_f(msg.yawspeed)),
        )
        self._log(f"/vehicle/{sysid}/odometry", self.ch.OdometryChannel, odo, ns)
        phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        self._pose(sysid, (msg.x, msg.y, msg.z, phi, theta, psi), ns, t)


def covariance_6x6(upper: list[float]) -> list[float]:
    """ODOMETRY's covariance (the 21 elements of the upper right triangle, row by row; NaN
    first: not known) as Foxglove's row-major 6x6, zeros when not known (its schema's rule)."""
    if not upper or not math.isfinite(upper[0]):
        return [0.0] * 36
    full = [0.0] * 36
    k = 0
    for i in range(6):
        for j in range(i, 6):
            full[6 * i + j] = full[6 * j + i] = _f(upper[k])
            k += 1
    return full


def _f(v: float) -> float:
    return v if math.isfinite(v) else 0.0


def partial_name(output: Path) -> Path:
    """Where a damaged .tlog's MCAP goes: NAME.partial.mcap beside NAME.mcap."""
    return output.with_name(f"{output.stem}.partial{output.suffix}")


#: pymavlink's mavlogfile's rule: after bytes that were no frame, a record time this far from
#: the last good one is no time (the records are out of step), and the reader slides on a byte
MAX_CLOCK_JUMP_S = 3 * 24 * 3600.0


class TlogRecords:
    """A .tlog's records in order as (offset, time of receipt s, message): its 8-byte times
    read here, its frames decoded by pymavlink's own parser (`mav`, robust: bytes that are no
    frame come back as BAD_DATA and are counted). As mavutil's mavlogfile reads them, without
    its per-message bookkeeping (a third of the time of a conversion). After iterating:
    `bad_bytes`, `first_bad_at`, `truncated_at` (the record cut short at the end), `read`."""

    def __init__(self, f: BinaryIO, mav: Any) -> None:
        self.f, self.mav = f, mav
        self.bad_bytes = 0
        self.first_bad_at: int | None = None
        self.truncated_at: int | None = None
        self.read = 0

    def _time(self, raw: bytes, last: float | None) -> float | None:
        """The record's time; after bad bytes, slide a byte at a time to a plausible one
        (those bytes counted as bad); None at the end of the file."""
        t = struct.unpack(">Q", raw)[0] * 1e-6
        if last is None:
            return t
        window = bytearray(raw)
        while abs(t - last) > MAX_CLOCK_JUMP_S:
            b = self.f.read(1)
            if not b:
                return None
            self.bad_bytes += 1
            window = window[1:] + b
            t = struct.unpack(">Q", bytes(window))[0] * 1e-6
        return t

    def __iter__(self) -> Iterator[tuple[int, float, Any]]:
        f, mav = self.f, self.mav
        last: float | None = None  # the last good record's time
        after_bad = False
        while True:
            start = f.tell()
            raw = f.read(8)
            if len(raw) < 8:
                if raw:
                    self.truncated_at = start  # cut within a record's time
                break
            t = self._time(raw, last if after_bad else None)
            if t is None:
                self.truncated_at = start
                break
            msg = None
            while msg is None:
                chunk = f.read(mav.bytes_needed())
                msg = mav.parse_char(chunk)
                if not chunk:
                    break
            if msg is None:  # the file ended within a frame
                self.truncated_at = start
                break
            if msg.get_type() == "BAD_DATA":
                self.bad_bytes += len(msg.data)
                self.first_bad_at = start if self.first_bad_at is None else self.first_bad_at
                after_bad = True
                continue
            after_bad, last = False, t
            yield start, t, msg
        self.read = f.tell()


def convert_tlog(source: Path, output: Path, all_json: bool = False) -> Conversion:
    """Convert `source` (.tlog) to `output` (.mcap). The MCAP is written under a temporary
    name and renamed at the end: to `output`, or for a damaged .tlog to partial_name(output)
    (and ConvertError raised, naming both). Raises ConvertError for a file that is not a
    readable .tlog at all."""
    from pymavlink.dialects.v20 import ardupilotmega as dialect

    problem = readable_problem(source)
    if problem is not None:
        raise ConvertError(f"{source}: {problem}")
    size = source.stat().st_size
    part = output.with_name(f".{output.name}.{os.getpid()}.part")
    try:
        out = _Writer(part)
    except RuntimeError as exc:
        raise ConvertError(f"{output}: cannot write: {sdk_reason(exc)}") from None
    counts: Counter[str] = Counter()
    try:
        mav = dialect.MAVLink(None)
        mav.robust_parsing = True
        derived = _Foxglove(out)
        with source.open("rb", buffering=1 << 20) as f:
            records = TlogRecords(f, mav)
            for _, t, msg in records:
                kind = msg.get_type()
                counts[kind] += 1
                ns = nanoseconds(t)
                sysid = msg.get_srcSystem()
                if all_json or kind not in IN_SCHEMAS:
                    comp = msg.get_srcComponent()
                    channel = out.json_channel(f"/mavlink/{sysid}/{comp}/{kind}", type(msg))
                    channel.base.log(json.dumps(message_fields(msg)).encode(), ns)
                    out.written += 1
                derived.convert(msg, kind, sysid, ns, t)
    except BaseException:
        out.close()
        part.unlink(missing_ok=True)
        raise
    out.close()
    conv = Conversion(
        source=source,
        output=output,
        messages=sum(counts.values()),
        written=out.written,
        by_type=dict(counts),
        bytes_read=records.read,
        size=size,
        bad_bytes=records.bad_bytes,
        first_bad_at=records.first_bad_at,
        truncated_at=records.truncated_at,
    )
    if conv.messages == 0:
        part.unlink(missing_ok=True)
        raise ConvertError(f"{source}: no MAVLink message in it: not a .tlog")
    if conv.damaged:
        partial = partial_name(output)
        os.replace(part, partial)
        raise ConvertError(
            f"{source}: damaged: {conv.damage()}; the {conv.messages} messages read before "
            f"and around it are in {partial} (not {output.name})"
        )
    os.replace(part, output)
    return conv
