"""STATUSTEXT beyond its 50 characters: chunks with an id, put back together on the other
side (wire/statustext.py), so that a vehicle's refusal reaches the user whole."""

from __future__ import annotations

import subprocess

import pytest

from tests.conftest import ROOT, WPT, start_sim
from wpt_service.wire.codec import MavCodec, mavlink
from wpt_service.wire.statustext import StatusTexts, statustext_chunks

CODEC = MavCodec(1, 1)
LONG = "mission seq 1 rejected: way-point is 394 km from the origin 63.4400,10.4000; " * 2


def wire(msgs):  # type: ignore[no-untyped-def]
    """The messages as a peer decodes them from the wire."""
    return [m for msg in msgs for m in CODEC.decode(CODEC.encode(msg))]


def test_a_text_that_fits_is_one_message_with_id_zero() -> None:
    (m,) = wire(statustext_chunks("armed", mavlink.MAV_SEVERITY_INFO, 7))
    assert (m.text, m.id, m.chunk_seq) == ("armed", 0, 0)
    assert StatusTexts().feed(m) == "armed"


def test_a_long_text_is_sent_in_chunks_and_put_back_together() -> None:
    msgs = wire(statustext_chunks(LONG, mavlink.MAV_SEVERITY_WARNING, 42))
    assert len(msgs) == 4 and {m.id for m in msgs} == {42}
    assert [m.chunk_seq for m in msgs] == [0, 1, 2, 3]
    texts = StatusTexts()
    assert [texts.feed(m) for m in msgs] == [None, None, None, LONG]


def test_a_text_of_whole_chunks_ends_with_an_empty_one() -> None:
    msgs = wire(statustext_chunks("x" * 100, mavlink.MAV_SEVERITY_INFO, 1))
    assert [len(m.text) for m in msgs] == [50, 50, 0]
    texts = StatusTexts()
    assert [texts.feed(m) for m in msgs][-1] == "x" * 100


def test_a_lost_chunk_is_marked_where_it_was() -> None:
    msgs = wire(statustext_chunks(LONG, mavlink.MAV_SEVERITY_INFO, 3))
    texts = StatusTexts()
    out = [texts.feed(m) for m in (msgs[0], msgs[2], msgs[3])]
    assert out[-1] == LONG[:50] + " ... " + LONG[100:]


def test_chunks_of_two_texts_interleaved_stay_apart() -> None:
    a = wire(statustext_chunks("a" * 70, mavlink.MAV_SEVERITY_INFO, 1))
    b = wire(statustext_chunks("b" * 70, mavlink.MAV_SEVERITY_INFO, 2))
    texts = StatusTexts()
    got = [texts.feed(m) for m in (a[0], b[0], b[1], a[1])]
    assert got == [None, None, "b" * 70, "a" * 70]


def test_a_chunked_text_needs_an_id() -> None:
    with pytest.raises(ValueError, match="an id of 1 to 65535"):
        statustext_chunks(LONG, mavlink.MAV_SEVERITY_INFO, 0)


def test_a_plan_far_from_a_bare_simulator_is_refused_whole_and_says_what_to_do() -> None:
    """missions/survey.plan (Oslofjord) against a wpt-sim started at its default origin: the
    vehicle's reason arrives whole, and the line says how to start the simulator there."""
    sim = start_sim()
    try:
        done = subprocess.run(
            [*WPT, "upload", "missions/survey.plan", "--connect", sim.url],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        sim.stop()
    assert done.returncode == 4, done.stdout + done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("wpt: missions/survey.plan: mission item 2 (seq 1, NAV_WAYPOINT"), line
    assert "the vehicle says: mission seq 1 rejected: way-point is 394 km from the origin" in line
    assert "the local frame reaches 100 km" in line
    assert line.endswith("start wpt-sim at the plan's home with --plan FILE"), line
