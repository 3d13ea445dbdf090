"""`wpt compile` (warm_up) leaves no kernel for a later process to compile."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

_CHECK = """
import os
from wpt_service.cmdline.warmup import kernels, warm_up
warm_up("all")
print(" ".join(k.py_func.__module__ + "." + k.py_func.__qualname__ for k in kernels()
               if not os.path.exists(k._cache._cache_file._index_path)))
"""


@pytest.mark.slow
def test_warm_up_compiles_every_kernel_into_an_empty_cache(tmp_path: Path) -> None:
    # every numba dispatcher of the core gets a cache entry from warm_up alone: otherwise each
    # process would find the cache cold and announce (and do) a compilation
    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        pytest.skip("NUMBA_DISABLE_JIT: nothing is compiled")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    r = subprocess.run(
        [sys.executable, "-c", _CHECK],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [], f"kernels warm_up never compiled: {r.stdout}"


def _fake_cache(directory: Path) -> list[Path]:
    files = [
        directory / n
        for n in (
            "model._nu_dot-412.py311.nbi",
            "model._nu_dot-412.py311.1.nbc",
            "autopilot._autopilot-141.py311.nbi",
            "other.f-1.py311.nbi",
        )
    ]
    for f in files:
        f.write_bytes(b"cached")
    return files


def test_kernels_compiled_from_other_sources_are_forgotten(tmp_path: Path) -> None:
    """numba checks only a kernel's own file: a cache stamped with another digest of the core's
    sources loses this package's kernels (and only those), then carries the new stamp."""
    from wpt_service.cmdline.warmup import SOURCES_STAMP, forget_stale_kernels, sources_digest

    files = _fake_cache(tmp_path)
    (tmp_path / SOURCES_STAMP).write_text("an older digest\n")
    digest = sources_digest()
    assert forget_stale_kernels(str(tmp_path), digest) == 3
    assert [f.exists() for f in files] == [False, False, False, True]  # not ours: kept
    assert (tmp_path / SOURCES_STAMP).read_text().strip() == digest


def test_kernels_compiled_from_these_sources_are_kept(tmp_path: Path) -> None:
    from wpt_service.cmdline.warmup import SOURCES_STAMP, forget_stale_kernels, sources_digest

    files = _fake_cache(tmp_path)
    digest = sources_digest()
    (tmp_path / SOURCES_STAMP).write_text(digest + "\n")
    assert forget_stale_kernels(str(tmp_path), digest) == 0
    assert all(f.exists() for f in files)


def test_the_digest_follows_every_core_source(tmp_path: Path, monkeypatch) -> None:
    """A change to any file of the core (not only a kernel's own) changes the digest."""
    import shutil

    from wpt_service.cmdline import warmup
    from wpt_service.core import kinematics

    core = Path(kinematics.__file__).parent
    copy = tmp_path / "core"
    shutil.copytree(core, copy, ignore=shutil.ignore_patterns("__pycache__"))
    fake = type("M", (), {"__file__": str(copy / "kinematics.py"), "__name__": "kinematics"})
    monkeypatch.setattr(warmup, "_kernel_modules", lambda: [fake])
    before = warmup.sources_digest()
    (copy / "model.py").write_text((copy / "model.py").read_text() + "\n# edited\n")
    assert warmup.sources_digest() != before


def test_a_long_compilation_is_not_silence() -> None:
    from wpt_service.cmdline.warmup import ticking

    said: list[str] = []
    with ticking(said.append, every_s=0.05):
        time.sleep(0.18)
    n = len(said)
    assert n >= 2 and all(s.endswith(" s ... ") for s in said), said
    time.sleep(0.12)
    assert len(said) == n  # the ticks stop with the work
    with ticking(None, every_s=0.01):  # nobody to tell: no thread, nothing said
        time.sleep(0.03)
