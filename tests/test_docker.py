"""docker/: the image and the compose stack. The end-to-end run needs a Docker daemon and
Compose; without them it is skipped and says why. The file checks always run."""

from __future__ import annotations

import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
DOCKER = ROOT / "docker"


def compose() -> dict:
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def scripts() -> set[str]:
    return set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])


def test_compose_file_has_the_three_services_and_both_transports() -> None:
    c = compose()
    assert set(c["services"]) == {"router", "sim", "service"}
    sim_cmd = " ".join(c["services"]["sim"]["command"])
    svc_cmd = " ".join(c["services"]["service"]["command"])
    assert "--zenoh" in sim_cmd and "--mavlink" in sim_cmd  # one setting selects the path
    assert "zenoh:1" in svc_cmd and "udpout:sim:14560" in svc_cmd  # by service name
    assert "../missions:/missions:ro" in c["services"]["service"]["volumes"]
    assert any(v.startswith("logs:") for v in c["services"]["service"]["volumes"])


def test_every_entrypoint_is_a_console_script_and_subcommand() -> None:
    from wpt_service.cli import build_parser

    c = compose()
    subcommands = set(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    for name, svc in c["services"].items():
        text = " ".join(svc["command"])
        for tool in ("wpt-sim", "wpt run", "wpt router"):
            if tool in text:
                exe, _, sub = tool.partition(" ")
                assert exe in scripts(), (name, exe)
                assert not sub or sub in subcommands, (name, sub)
    dockerfile = (DOCKER / "Dockerfile").read_text()
    assert "ARG BASE=python:3.11-slim" in dockerfile and "USER wpt" in dockerfile
    assert "HEALTHCHECK" in dockerfile


def test_zenoh_configs_are_json5_zenoh_accepts() -> None:
    import zenoh

    for name in ("router.json5", "client.json5"):
        zenoh.Config.from_file(str(DOCKER / "zenoh" / name))  # raises if zenoh rejects it


def _have_docker() -> str | None:
    if shutil.which("docker") is None:
        return "no docker CLI"
    if subprocess.run(["docker", "info"], capture_output=True, timeout=30).returncode != 0:
        return "no Docker daemon (docker info fails)"
    if _compose_cmd() is None:
        return "no Docker Compose (neither 'docker compose' nor 'docker-compose')"
    return None


def _compose_cmd() -> list[str] | None:
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return None


@pytest.mark.slow
@pytest.mark.parametrize("transport", ["zenoh", "udp"])
def test_the_stack_flies_the_case_study_to_completion(transport: str) -> None:
    reason = _have_docker()
    if reason is not None:
        pytest.skip(f"{reason}: run it where a Docker daemon and Compose are (README, Containers)")
    if subprocess.run(["docker", "image", "inspect", "wpt:latest"],
                      capture_output=True).returncode != 0:  # fmt: skip
        r = subprocess.run(["bash", str(DOCKER / "build.sh")], cwd=ROOT, capture_output=True,
                           text=True, timeout=1800)  # fmt: skip
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    cmd = [*_compose_cmd(), "-f", str(DOCKER / "compose.yaml"), "-p", f"wpt-test-{transport}"]
    env = {"TRANSPORT": transport, "PATH": "/usr/local/bin:/usr/bin:/bin:/usr/sbin:/sbin"}
    try:
        r = subprocess.run([*cmd, "up", "--exit-code-from", "service"], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=900)  # fmt: skip
    finally:
        subprocess.run([*cmd, "down", "-v"], cwd=ROOT, env=env, capture_output=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "reached 6/6 in" in r.stdout
