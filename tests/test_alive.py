"""cmdline/alive: the file a container's health check reads, touched at most once a second."""

from __future__ import annotations

import logging
import os
from pathlib import Path

from wpt_service.cmdline.alive import AliveFile


def test_the_first_beat_creates_the_file_and_later_ones_touch_it_once_a_second(
    tmp_path: Path,
) -> None:
    path = tmp_path / "wpt.alive"
    alive = AliveFile(str(path), every_s=1.0)
    alive.beat(100.0)
    assert path.exists()
    os.utime(path, (1.0, 1.0))
    alive.beat(100.5)  # within the second: not touched
    assert path.stat().st_mtime == 1.0
    alive.beat(101.0)
    assert path.stat().st_mtime > 1.0


def test_a_file_it_cannot_write_is_said_once_and_then_left_alone(tmp_path: Path, caplog) -> None:
    alive = AliveFile(str(tmp_path / "no-such-dir" / "wpt.alive"))
    with caplog.at_level(logging.WARNING):
        alive.beat(0.0)
        alive.beat(5.0)
    assert [r.getMessage().count("cannot be written") for r in caplog.records] == [1]
    assert alive.path is None


def test_without_the_variable_nothing_is_written(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("WPT_ALIVE_FILE", raising=False)
    monkeypatch.chdir(tmp_path)
    AliveFile.from_env().beat(0.0)
    assert list(tmp_path.iterdir()) == []
