"""Every frame on the wire is what it was before the protocol path was cut (issue #49): a
deterministic flight's frames (tests/wire_capture.py), by kind and sender, against the capture
in tests/data/wire_frames.json, made at commit 2456a8f, before the first cut (what decodes,
what is batched into a datagram, what the tlog writes). The same frames in the same numbers,
byte for byte but the sequence number and the checksum.

The frames carry floating point computed by numba for this CPU, with the locked versions: on
another CPU, or against the newest releases (make test-latest), the capture does not apply,
and the test says so rather than compare. The capture is remade by `python -m
tests.wire_capture` (say why in the commit).
"""

from __future__ import annotations

import json
import os

import pytest

from tests.wire_capture import CAPTURE, CAPTURED, capture, host_cpu

RECORD = json.loads(CAPTURE.read_text())


@pytest.mark.parametrize("profile", CAPTURED)
def test_a_flights_frames_are_the_captured_frames(profile: str) -> None:
    if os.environ.get("WPT_LOCKED") == "0":
        pytest.skip("the capture holds for the locked versions (make test), not the newest")
    if host_cpu() != RECORD["cpu"]:
        pytest.skip(f"captured on {RECORD['cpu']}, this is {host_cpu()}: numba's floating "
                    "point may differ (python -m tests.wire_capture remakes it)")  # fmt: skip
    got = capture(profile)
    want = RECORD["profiles"][profile]
    assert sorted(got) == sorted(want), "kinds of frame differ"
    differ = {k: (got[k][0], want[k][0]) for k in want if got[k] != want[k]}
    assert differ == {}, f"frames that differ (count now, captured): {differ}"
