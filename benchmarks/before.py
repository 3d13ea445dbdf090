"""The code the benchmarks compare against, measured side by side in the same run.

`measure(module, function, *args)` runs a benchmark function of this directory (today's
benchmark code) against the package as it was at BEFORE_COMMIT, in a process of its own: the
commit's `wpt_service` and `sim_vehicle` are extracted once (`git archive`) into
`.venv/bench-before/`, with their own numba cache, and put ahead of today's on the path. The
tables print both figures; on a shared machine only figures measured side by side compare
(the noise moves both).

Issue #16's own figures (commit 68c38e9, before its first item, measured on this machine on a
busier day) and its targets are kept below for reference.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from functools import cache
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

#: the code before issue #16's second round (lazy results, the closed loop in one kernel);
#: WPT_BENCH_BEFORE=<commit> compares against another commit instead (e.g. a branch's base)
BEFORE_COMMIT = os.environ.get("WPT_BENCH_BEFORE", "da5fb7f")
LABEL = f"before = commit {BEFORE_COMMIT}, measured in the same run"

#: issue #16's figures before its first item (commit 68c38e9), and the targets
ISSUE_COMMIT = "68c38e9"
AUTOPILOT_US = {"exact": 43.7, "actuator": 35.8}
AUTOPILOT_TARGET_US = 10.0
PLANT_US = {"nps-auv2": 18.0, "remus100": 15.5}
PLANT_TARGET_US = 8.0
CLOSED_LOOP_RTF = {"nps-auv2": 328.0, "remus100": 282.0}
CLOSED_LOOP_TARGET_RTF = 1000.0
COMPILE_S = 16.0
COMPILE_TARGET_S = 8.0
#: the perturbed flight before issue #29 compiled it (one Python iteration per period)
PERTURBED_BEFORE_COMMIT = "aa61b83"


@cache
def tree(commit: str = BEFORE_COMMIT) -> Path | None:
    """The package at `commit`, extracted once; None without git or the commit."""
    base = ROOT / ".venv" / "bench-before"
    target = base / commit
    if (target / "wpt_service").is_dir() and (target / "sim_vehicle").is_dir():
        return target
    try:
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", commit, "wpt_service", "sim_vehicle"],
            capture_output=True,
            check=True,
            timeout=60,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    base.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=base) as tmp:
        path = Path(tmp) / "a.tar"
        path.write_bytes(archive)
        with tarfile.open(path) as tar:
            tar.extractall(Path(tmp) / "x", filter="data")
        shutil.rmtree(target, ignore_errors=True)  # one extracted before sim_vehicle was
        (Path(tmp) / "x").rename(target)
    return target


def env(cache_dir: str | None = None, commit: str = BEFORE_COMMIT) -> dict[str, str] | None:
    """The environment of a process that imports the package at `commit` (its own numba
    cache unless cache_dir is given); None when it cannot be made."""
    old = tree(commit)
    if old is None:
        return None
    return dict(
        os.environ,
        PYTHONPATH=os.pathsep.join((str(old), str(ROOT))),
        PYTHONDONTWRITEBYTECODE="1",
        NUMBA_CACHE_DIR=cache_dir or str(old.parent / f"{commit}-cache"),
    )


def measure(module: str, function: str, *args: object, commit: str = BEFORE_COMMIT) -> Any:
    """benchmarks.module.function(*args) run against the code at `commit` (BEFORE_COMMIT by
    default; its result, through JSON); None when that code cannot be had or the run fails."""
    environment = env(commit=commit)
    if environment is None:
        return None
    code = (
        "import json, sys\n"
        f"from benchmarks.{module} import {function} as f\n"
        "print(json.dumps(f(*json.loads(sys.argv[1]))))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, json.dumps(args)],
        cwd=ROOT / "benchmarks",  # not ROOT: today's package must not come first
        env=environment,
        capture_output=True,
        text=True,
        timeout=900,
    )
    if r.returncode != 0:
        print(f"(before: {module}.{function} failed: {r.stderr.strip()[-300:]})")
        return None
    return json.loads(r.stdout.strip().splitlines()[-1])
