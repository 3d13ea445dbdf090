"""requirements/lock.txt: every dependency pyproject.toml declares is pinned there, at a version
pyproject.toml admits, and `make test` runs on exactly those versions (`make lock` refreshes it)."""

from __future__ import annotations

import re
import tomllib

import pytest
from lockfile import LOCK, ROOT, installed, lock_lines, locked_install, pins
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
BUILD_IN = ROOT / "requirements" / "build.in"
MAVPROXY_IN = ROOT / "requirements" / "mavproxy.in"
MAVPROXY_LOCK = ROOT / "requirements" / "mavproxy.txt"


def declared() -> list[Requirement]:
    """What pyproject.toml (dependencies, the dev extra, the build system) and build.in ask for."""
    project = PYPROJECT["project"]
    texts = [*project["dependencies"], *project["optional-dependencies"]["dev"]]
    texts += PYPROJECT["build-system"]["requires"]
    texts += [ln.split("#", 1)[0].strip() for ln in BUILD_IN.read_text().splitlines()]
    return [Requirement(t) for t in texts if t]


@pytest.mark.parametrize("req", declared(), ids=str)
def test_every_declared_requirement_is_pinned_at_a_version_it_admits(req: Requirement) -> None:
    pinned = pins()
    name = canonicalize_name(req.name)
    assert name in pinned, f"{req.name} is not in {LOCK.name}: run `make lock`"
    assert req.specifier.contains(pinned[name], prereleases=True), (
        f"{LOCK.name} pins {req.name}=={pinned[name]}, which {req} refuses: run `make lock`"
    )
    # an extra asked for (dask[distributed]) is pinned too
    for extra in req.extras:
        assert extra in pinned, f"{req}: its extra {extra} is not in {LOCK.name}"


def test_every_line_of_the_lock_is_an_exact_pin() -> None:
    reqs = lock_lines(LOCK)
    assert len(reqs) > 40  # the whole tree, not just the direct dependencies
    for req in reqs:
        assert [s.operator for s in req.specifier] == ["=="], str(req)


def test_the_lock_says_which_command_made_it_and_make_lock_runs_that_command() -> None:
    header = LOCK.read_text().splitlines()[1]
    assert "uv pip compile" in header and "--universal" in header and "--extra dev" in header
    makefile = (ROOT / "Makefile").read_text()
    assert "--universal --python-version 3.11" in makefile
    assert "pyproject.toml requirements/build.in --extra dev -o $(LOCK)" in makefile


@pytest.mark.skipif(
    not locked_install(), reason="make test-latest: the newest releases, not the lock"
)
def test_the_environment_under_test_is_the_locked_one() -> None:
    wrong = {
        name: (version, installed(name))
        for name, version in pins().items()
        if installed(name) not in (version, None)
    }
    missing = [name for name in pins() if installed(name) is None]
    assert not wrong, f"installed versions differ from {LOCK.name} (locked, installed): {wrong}"
    assert not missing, f"pinned but not installed: {missing}"


def test_mavproxy_is_locked_at_the_version_its_input_names() -> None:
    (wanted,) = [
        Requirement(ln) for ln in MAVPROXY_IN.read_text().splitlines() if ln and ln[0] != "#"
    ]
    assert pins(MAVPROXY_LOCK)[canonicalize_name(wanted.name)] == re.sub(
        "^==", "", str(wanted.specifier)
    )
