"""A kernel cache numba can use, under any uid and on a read-only root filesystem.

numba uses a cache directory only if it can write to it: its locators create a temporary
file there to find out, and a decorated kernel whose cache it cannot place raises
("cannot cache function ...: no locator available") as its module is imported. A container
image carries the kernels compiled at build time in `NUMBA_CACHE_DIR` (/opt/wpt-cache); run
as another uid than the one that owns it (Kubernetes `runAsUser`, OpenShift's random uid),
or with `--read-only`, that directory is not writable. So each program, before numba is
imported, calls `usable_cache`: a `NUMBA_CACHE_DIR` it cannot write is copied (15 MB in the image,
milliseconds) to the temporary directory, `$TMPDIR` or /tmp (a tmpfs in a hardened
container), and `NUMBA_CACHE_DIR` points there. The kernels load from the copy and are not
compiled again: numba's index keys on the kernels' source files, which did not move.

This module imports nothing heavy (it runs before numba).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path


class CacheUnusableError(Exception):
    """Neither NUMBA_CACHE_DIR nor the temporary directory can be written."""


def _writable(path: Path) -> bool:
    return path.is_dir() and os.access(path, os.W_OK | os.X_OK)


def usable_cache(environ: dict[str, str] | os._Environ[str] = os.environ) -> str | None:
    """Make `environ["NUMBA_CACHE_DIR"]` a directory numba can use. Returns the directory it
    was moved to (a copy of the original's kernels), or None when nothing was changed: no
    NUMBA_CACHE_DIR (numba then caches beside the modules) or a writable one. Raises
    CacheUnusableError when no writable place is found."""
    given = environ.get("NUMBA_CACHE_DIR", "")
    if not given:
        return None
    source = Path(given)
    if _writable(source) or (not source.exists() and _creatable(source)):
        return None
    try:
        temp = Path(tempfile.gettempdir())  # raises when no candidate is writable
    except FileNotFoundError:
        temp = Path("/tmp")
    if not _writable(temp):
        raise CacheUnusableError(
            f"NUMBA_CACHE_DIR={given} is not writable by uid {os.getuid()}, and neither is "
            f"the temporary directory {temp}: give a writable one (a tmpfs at /tmp: "
            "docker run --tmpfs /tmp; in Kubernetes an emptyDir mounted at /tmp) or "
            "NUMBA_CACHE_DIR=<a writable directory>"
        )
    target = temp / f"wpt-kernels-{os.getuid()}"
    try:
        if not _ours(target):  # another user's (a shared /tmp) is never loaded: a private one
            target = Path(tempfile.mkdtemp(prefix=f"{target.name}-", dir=temp))
            _copy(source, target)
        elif not target.is_dir():
            _copy(source, target)
    except OSError as exc:  # a full tmpfs, an unreadable kernel
        raise CacheUnusableError(
            f"NUMBA_CACHE_DIR={given} is not writable by uid {os.getuid()}, and its kernels "
            f"could not be copied to {target}: {exc.strerror or exc}"
        ) from None
    environ["NUMBA_CACHE_DIR"] = str(target)
    return str(target)


def _ours(path: Path) -> bool:
    """`path` is absent, or a directory of this uid that no one else can write."""
    try:
        st = path.lstat()
    except FileNotFoundError:
        return True
    return (
        path.is_dir()
        and not path.is_symlink()
        and st.st_uid == os.getuid()
        and not (st.st_mode & 0o022)
    )


def _creatable(path: Path) -> bool:
    """`path` does not exist and its nearest existing parent is writable (numba makes it)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return _writable(parent)


def _copy_tree(source: Path, target: Path) -> None:
    """The files under `source` into `target`, writable by this uid alone (the originals' modes
    are not copied: the source was read-only, and numba writes its index beside them)."""
    if not source.is_dir():
        return
    for directory, _, files in os.walk(source):
        into = target / Path(directory).relative_to(source)
        into.mkdir(mode=0o700, exist_ok=True)
        for name in files:
            shutil.copyfile(Path(directory) / name, into / name)


def _copy(source: Path, target: Path) -> None:
    """Copy the kernels (if any) into `target`: an empty private directory directly, else
    under a temporary name, then renamed (a second process starting at the same time finds
    either nothing or the whole copy)."""
    if target.is_dir():
        _copy_tree(source, target)
        return
    part = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        _copy_tree(source, part)
        os.replace(part, target)
    except OSError:
        shutil.rmtree(part, ignore_errors=True)
        if not target.is_dir():  # not a concurrent copy that won the rename
            raise
