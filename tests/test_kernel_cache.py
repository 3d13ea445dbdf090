"""cmdline/kernel_cache: a NUMBA_CACHE_DIR the process cannot write (a read-only image, another
uid) is copied to the temporary directory before numba is imported; the kernels then load
from the copy and are not compiled again."""

from __future__ import annotations

import os
import stat
import subprocess
import tempfile
from pathlib import Path

import pytest

from tests.conftest import WPT, WPT_SIM
from wpt_service.cmdline.kernel_cache import CacheUnusableError, usable_cache

ROOT = Path(__file__).resolve().parent.parent


def _read_only(path: Path) -> None:
    for p in [path, *path.rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


@pytest.fixture
def unprivileged(monkeypatch) -> None:
    """Permissions as a non-root user sees them, also when the tests run as root (who writes
    anywhere): the owner's write bit decides. The containers' tests run a real other uid."""
    if os.geteuid() != 0:
        return
    import wpt_service.cmdline.kernel_cache as kc

    def access(path: str | os.PathLike[str], mode: int) -> bool:
        st = os.stat(path)
        return not (mode & os.W_OK) or bool(st.st_mode & stat.S_IWUSR)

    monkeypatch.setattr(kc.os, "access", access)


def test_a_writable_cache_is_left_as_it_is(tmp_path: Path) -> None:
    env = {"NUMBA_CACHE_DIR": str(tmp_path)}
    assert usable_cache(env) is None and env["NUMBA_CACHE_DIR"] == str(tmp_path)


def test_no_cache_dir_is_left_to_numba() -> None:
    env: dict[str, str] = {}
    assert usable_cache(env) is None and env == {}


def test_a_cache_dir_numba_can_create_is_left_as_it_is(tmp_path: Path) -> None:
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "new" / "cache")}
    assert usable_cache(env) is None


@pytest.mark.usefixtures("unprivileged")
def test_a_read_only_cache_is_copied_to_the_temporary_directory(
    tmp_path, monkeypatch, unprivileged
) -> None:
    cache, temp = tmp_path / "cache", tmp_path / "tmp"
    (cache / "core").mkdir(parents=True)
    (cache / "core" / "model._thrust-629.py311.nbi").write_bytes(b"index")
    _read_only(cache)
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    env = {"NUMBA_CACHE_DIR": str(cache)}
    moved = usable_cache(env)
    assert moved == env["NUMBA_CACHE_DIR"] == str(temp / f"wpt-kernels-{os.getuid()}")
    assert (Path(moved) / "core" / "model._thrust-629.py311.nbi").read_bytes() == b"index"
    assert os.access(moved, os.W_OK)
    # a second process finds the copy and uses it as it is
    assert usable_cache({"NUMBA_CACHE_DIR": str(cache)}) == moved


@pytest.mark.usefixtures("unprivileged")
def test_another_users_copy_in_a_shared_tmp_is_never_used(
    tmp_path, monkeypatch, unprivileged
) -> None:
    cache, temp = tmp_path / "cache", tmp_path / "tmp"
    cache.mkdir()
    (cache / "k.nbi").write_bytes(b"ours")
    _read_only(cache)
    planted = temp / f"wpt-kernels-{os.getuid()}"
    planted.mkdir(parents=True)
    planted.chmod(0o777)  # anyone could have put kernels in it
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    moved = usable_cache({"NUMBA_CACHE_DIR": str(cache)})
    assert moved is not None and Path(moved) != planted
    assert (Path(moved) / "k.nbi").read_bytes() == b"ours"


@pytest.mark.usefixtures("unprivileged")
def test_no_writable_place_is_one_clear_error(tmp_path, monkeypatch) -> None:
    cache, temp = tmp_path / "cache", tmp_path / "tmp"
    cache.mkdir()
    temp.mkdir()
    _read_only(cache)
    _read_only(temp)
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    with pytest.raises(CacheUnusableError, match=r"not writable.*--tmpfs /tmp"):
        usable_cache({"NUMBA_CACHE_DIR": str(cache)})


def test_the_programs_run_from_a_cache_they_cannot_write(tmp_path: Path) -> None:
    """`wpt --version` and `wpt-sim --help` with NUMBA_CACHE_DIR a read-only directory (as
    root: a path under a regular file, which no one can create): no crash in numba's locator."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(blocker / "cache"), "TMPDIR": str(tmp_path)}
    for cmd in (
        [*WPT, "--version"],
        [*WPT_SIM, "--help"],
    ):
        r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr


@pytest.mark.usefixtures("unprivileged")
def test_a_copy_that_fails_is_one_clear_error(tmp_path, monkeypatch) -> None:
    import errno
    import shutil

    cache, temp = tmp_path / "cache", tmp_path / "tmp"
    cache.mkdir()
    (cache / "k.nbi").write_bytes(b"index")
    _read_only(cache)
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))

    def full(*_args: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(shutil, "copyfile", full)
    with pytest.raises(CacheUnusableError, match=r"could not be copied.*No space left"):
        usable_cache({"NUMBA_CACHE_DIR": str(cache)})
    assert not list(temp.iterdir())  # no half copy left under the name a next run would use
