"""The codec: bad frames dropped and counted; MAVLink 2 signing with replay protection."""

from __future__ import annotations

from wpt_service.wire.codec import MavCodec, mavlink

KEY = bytes(range(32))


def hb() -> mavlink.MAVLink_heartbeat_message:
    return mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)


def test_signed_frames_with_the_key_are_accepted() -> None:
    tx, rx = MavCodec(255, 190, KEY), MavCodec(1, 1, KEY)
    msgs = rx.decode(tx.encode(hb()), "peer")
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.stats.bad_signature == 0


def test_unsigned_and_wrong_key_frames_are_rejected_and_counted() -> None:
    rx = MavCodec(1, 1, KEY)
    assert rx.decode(MavCodec(255, 190).encode(hb()), "a") == []
    assert rx.decode(MavCodec(255, 190, b"\x07" * 32).encode(hb()), "b") == []
    assert rx.stats.bad_signature == 2 and rx.stats.received == 0


def test_a_replayed_frame_is_rejected() -> None:
    tx, rx = MavCodec(255, 190, KEY), MavCodec(1, 1, KEY)
    frame = tx.encode(hb())
    assert len(rx.decode(frame, "p")) == 1
    assert rx.decode(frame, "p") == []  # same timestamp again
    assert rx.decode(frame, "another peer") == []  # the replay state is shared
    assert rx.stats.bad_signature == 2


def test_a_forged_frame_with_a_huge_timestamp_locks_nobody_out() -> None:
    tx, rx = MavCodec(255, 190, KEY), MavCodec(1, 1, KEY)
    assert len(rx.decode(tx.encode(hb()), "p")) == 1
    # same stream (link id 0, system 255, component 190), wrong key, timestamp in 2096
    forger = MavCodec(255, 190, b"\x01" * 32, now_unix=4e9)
    assert rx.decode(forger.encode(hb()), "p") == []
    # the genuine sender's next frame is still accepted
    assert len(rx.decode(tx.encode(hb()), "p")) == 1


def test_garbage_and_bad_crc_are_dropped_and_counted() -> None:
    rx = MavCodec(1, 1)
    good = MavCodec(255, 190).encode(hb())
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    assert rx.decode(bytes(bad), "p") == []
    assert rx.decode(good[:7], "q") == []  # truncated: nothing to decode yet
    rx.decode(b"\xfd" + b"\x00" * 40, "r")  # must not raise
    assert rx.stats.bad_frames >= 1
    assert len(rx.decode(good, "s")) == 1


def test_a_frame_signed_before_a_restart_is_refused_after_it() -> None:
    """A signed ARM captured 20 s before the vehicle restarted: pymavlink alone would take it
    (a new stream may be a minute old); the restarted codec refuses what predates it."""
    import time

    now = time.time()
    arm = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    captured = MavCodec(255, 190, KEY, now_unix=now - 20.0).encode(arm)
    restarted = MavCodec(1, 1, KEY, now_unix=now)
    assert restarted.decode(captured, "attacker") == []
    assert restarted.stats.bad_signature == 1
    # a genuine sender, running since long before the restart, signs with the wall clock
    genuine = MavCodec(255, 190, KEY)
    genuine._encoder.signing.timestamp -= 100 * 10**5  # its counter lags the clock by 100 s
    assert len(restarted.decode(genuine.encode(arm), "gcs")) == 1


def test_sequence_numbers_advance_frame_by_frame() -> None:
    tx, rx = MavCodec(255, 190), MavCodec(1, 1)
    seqs = [rx.decode(tx.encode(hb()), "p")[0].get_seq() for _ in range(300)]
    assert seqs[:3] == [0, 1, 2] and seqs[256] == 0 and seqs[299] == 43


def test_frames_missing_from_a_senders_sequence_are_counted_as_lost() -> None:
    tx, rx = MavCodec(255, 190), MavCodec(1, 1)
    frames = [tx.encode(hb()) for _ in range(300)]
    for k, f in enumerate(frames):
        if k % 10 != 3:  # every tenth frame lost, across the counter's wrap at 256
            rx.decode(f, "p")
    assert rx.stats.lost == 30
    rx.decode(frames[-1], "p")  # a duplicate is not loss
    assert rx.stats.lost == 30


# ---- frames the owner never reads: counted, left undecoded ----------------------------------


def attitude() -> mavlink.MAVLink_attitude_message:
    return mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)


def test_frames_the_owner_never_reads_are_counted_and_not_decoded() -> None:
    tx, rx = MavCodec(1, 1), MavCodec(240, 190)
    rx.leave_undecoded({"ATTITUDE"})
    data = tx.encode(hb()) + tx.encode(attitude()) + tx.encode(hb())
    got = rx.decode(data, "peer")
    assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]
    assert (rx.stats.received, rx.stats.undecoded, rx.stats.lost) == (2, 1, 0)


def test_undecoded_frames_still_count_loss_in_the_order_they_came() -> None:
    tx, rx = MavCodec(1, 1), MavCodec(240, 190)
    rx.leave_undecoded({"ATTITUDE"})
    frames = [tx.encode(m) for m in (hb(), attitude(), hb(), attitude(), hb())]
    rx.decode(frames[0] + frames[1] + frames[2], "peer")  # one datagram, mixed
    rx.decode(frames[4], "peer")  # frames[3], an undecoded kind, lost on the way
    assert rx.stats.lost == 1
    assert rx.stats.undecoded == 1


def test_a_datagram_that_is_not_whole_frames_is_parsed_as_before() -> None:
    tx, rx = MavCodec(1, 1), MavCodec(240, 190)
    rx.leave_undecoded({"ATTITUDE"})
    good = tx.encode(hb())
    bad = bytearray(tx.encode(hb()))
    bad[-1] ^= 0xFF  # a checksum that fails
    got = rx.decode(b"\x00garbage" + good + bytes(bad), "peer")
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert rx.stats.bad_frames >= 1 and rx.stats.undecoded == 0


def test_a_bad_frame_of_a_kind_that_is_read_is_still_counted() -> None:
    tx, rx = MavCodec(1, 1), MavCodec(240, 190)
    rx.leave_undecoded({"ATTITUDE"})
    bad = bytearray(tx.encode(hb()))
    bad[-1] ^= 0xFF
    assert rx.decode(bytes(bad) + tx.encode(attitude()), "peer") == []
    assert (rx.stats.bad_frames, rx.stats.undecoded) == (1, 1)


def test_with_signing_every_frame_is_decoded_and_checked() -> None:
    key = bytes(range(32))
    tx, rx = MavCodec(1, 1, signing_key=key), MavCodec(240, 190, signing_key=key)
    rx.leave_undecoded({"ATTITUDE"})
    got = rx.decode(tx.encode(attitude()), "peer")
    assert [m.get_type() for m in got] == ["ATTITUDE"] and rx.stats.undecoded == 0
    forged = MavCodec(1, 1).encode(attitude())  # unsigned
    assert rx.decode(forged, "peer") == [] and rx.stats.bad_signature == 1


def test_a_datagram_of_several_frames_reads_back_whole_from_the_tlog(tmp_path) -> None:
    """ArduPilot packs several frames into one UDP datagram: the tlog gives each its own
    timestamp, so that pymavlink's log reader (one frame per timestamp) reads them all."""
    from pymavlink import mavutil

    from wpt_service.links.link import Link
    from wpt_service.links.memory import MemoryTransport

    tx = MavCodec(1, 1)
    vehicle, service = MemoryTransport(("vehicle", 1)), MemoryTransport(("service", 2))
    vehicle.peer, service.peer = service, vehicle
    path = tmp_path / "packed.tlog"
    with path.open("wb") as tlog:
        link = Link(service, MavCodec(240, 190), tlog=tlog)
        vehicle.send(tx.encode(hb()) + tx.encode(attitude()) + tx.encode(hb()))
        vehicle.send(b"\x00 not a frame")
        assert [m.get_type() for m, _ in link.receive(0)] == ["HEARTBEAT", "ATTITUDE", "HEARTBEAT"]
    log = mavutil.mavlink_connection(str(path))
    kinds = []
    while (m := log.recv_match()) is not None:
        kinds.append(m.get_type())
    assert kinds[:3] == ["HEARTBEAT", "ATTITUDE", "HEARTBEAT"]


def test_mavlink_1_frames_beside_mavlink_2_are_decoded() -> None:
    from pymavlink.dialects.v10 import common as v1

    old = v1.MAVLink(None, srcSystem=1, srcComponent=1)
    frame_v1 = bytes(v1.MAVLink_heartbeat_message(12, 3, 0, 0, 0, 3).pack(old))
    tx, rx = MavCodec(1, 1), MavCodec(240, 190)
    rx.leave_undecoded({"ATTITUDE"})
    got = rx.decode(frame_v1 + tx.encode(attitude()) + tx.encode(hb()), "peer")
    assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]
    assert rx.stats.undecoded == 1
