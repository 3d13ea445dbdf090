"""The pinned environment: what requirements/lock.txt pins for this interpreter, and whether
the packages installed here are those pins (`make test`) or newer ones (`make test-latest`)."""

from __future__ import annotations

import os
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent
LOCK = ROOT / "requirements" / "lock.txt"
#: the packages whose binaries decide a float's last bit in the compiled flight
NUMERIC_STACK = ("numpy", "numba", "llvmlite")


def lock_lines(path: Path) -> list[Requirement]:
    """Every requirement of a uv/pip-compile lock file, comments and options left out."""
    reqs = []
    for line in path.read_text(encoding="utf-8").splitlines():
        text = line.split("#", 1)[0].strip()
        if text and not text.startswith("-"):
            reqs.append(Requirement(text))
    return reqs


def pins(path: Path = LOCK) -> dict[str, str]:
    """Package name (canonical) -> the version pinned for this interpreter and platform."""
    out: dict[str, str] = {}
    for req in lock_lines(path):
        if req.marker is not None and not req.marker.evaluate():
            continue
        (spec,) = req.specifier
        if spec.operator != "==":
            raise ValueError(f"{path}: {req} is not pinned with ==")
        out[canonicalize_name(req.name)] = spec.version
    return out


def installed(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def locked_install() -> bool:
    """True unless the suite runs against the newest releases (make test-latest: WPT_LOCKED=0)."""
    return os.environ.get("WPT_LOCKED", "1") != "0"


def same_binaries_as_lock(names: Iterable[str] = NUMERIC_STACK) -> bool:
    """Whether each of these packages is installed at exactly the lock's version."""
    locked = pins()
    return all(installed(n) == locked.get(canonicalize_name(n)) for n in names)
