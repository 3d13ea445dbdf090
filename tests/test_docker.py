"""docker/: the image, the compose stacks and the Kubernetes example.

The file checks always run. The engine's tests need a Docker daemon and Compose (v2's
`docker compose` or v1's `docker-compose`): without them they are skipped and say why; `.ci/run`
installs and starts an engine where it can. They build the image from this checkout
(docker/build.sh, tagged by its revision) once per session, and run it as operators do:
read-only with an arbitrary uid, both stacks to 6/6, the two-host recipe with a ground
station watching, logs to a bind mount, and the health check turning unhealthy.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.integration  # starts processes or opens sockets

ROOT = Path(__file__).resolve().parent.parent
DOCKER = ROOT / "docker"

#: each stack is its own compose project: its directory's name
STACKS = ("wpt-zenoh", "wpt-udp", "wpt-vehicle", "wpt-ground")
HARDENED = {"read_only": True, "tmpfs": ["/tmp"], "cap_drop": ["ALL"]}
#: the image's health check: a loop that stops is unhealthy within 3 periods of the check
HEALTH_INTERVAL_S = 15


def compose(stack: str) -> dict:
    return yaml.safe_load((DOCKER / stack / "compose.yaml").read_text())


def scripts() -> set[str]:
    return set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])


def test_each_stack_is_its_own_project_and_only_zenoh_runs_a_router() -> None:
    z, u = compose("wpt-zenoh"), compose("wpt-udp")
    assert set(z["services"]) == {"router", "sim", "service"}
    assert set(u["services"]) == {"sim", "service"}  # MAVLink/UDP needs no router
    assert "--zenoh" in z["services"]["sim"]["command"]
    assert "--mavlink" in u["services"]["sim"]["command"]
    assert "zenoh:1" in z["services"]["service"]["command"]
    assert "udpout:sim:14560" in u["services"]["service"]["command"]  # by service name
    for c in (z, u, compose("wpt-ground")):
        assert "../../missions:/missions:ro" in c["services"]["service"]["volumes"]
        assert any(v.startswith("logs:") for v in c["services"]["service"]["volumes"])
    # one directory each: the project (and its volume) is named after it, in v1 and v2 alike
    assert len({(DOCKER / s / "compose.yaml").parent.name for s in STACKS}) == len(STACKS)


def test_every_service_runs_hardened_and_without_compose_v2_only_keys() -> None:
    for stack in STACKS:
        c = compose(stack)
        assert "name" not in c and "version" not in c, stack  # v1 rejects `name`
        for name, svc in c["services"].items():
            for key, value in HARDENED.items():
                assert svc.get(key) == value, (stack, name, key)


def test_the_two_host_recipe_publishes_the_router_and_a_ground_station_port() -> None:
    vehicle, ground = compose("wpt-vehicle"), compose("wpt-ground")
    assert set(vehicle["services"]) == {"router", "sim"}
    assert set(ground["services"]) == {"service"}  # the service-only host starts only it
    assert any(p.endswith(":7447:7447") for p in vehicle["services"]["router"]["ports"])
    assert any(p.endswith(":14551:14551/udp") for p in vehicle["services"]["sim"]["ports"])
    assert "--gcs" in vehicle["services"]["sim"]["command"]
    conf = (DOCKER / "zenoh" / "ground.json5").read_text()
    assert "tcp/vehicle-host:7447" in conf
    assert any(h.startswith("vehicle-host:") for h in ground["services"]["service"]["extra_hosts"])


def test_the_build_context_leaves_out_what_the_image_does_not_need() -> None:
    lines = (ROOT / ".dockerignore").read_text().splitlines()
    ignore = [ln.strip() for ln in lines if ln.strip() and not ln.startswith("#")]
    assert ignore[0] == "*" and "**/__pycache__" in ignore  # an allow-list; no host caches
    for needed in ("!docker/wheels/", "!wpt_service/", "!sim_vehicle/", "!missions/"):
        assert needed in ignore


def test_every_entrypoint_is_a_console_script_and_subcommand() -> None:
    from wpt_service.cli.main import build_parser

    subcommands = set(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    for stack in STACKS:
        for name, svc in compose(stack)["services"].items():
            text = " ".join(svc["command"])
            for tool in ("wpt-sim", "wpt run", "wpt router"):
                if tool in text:
                    exe, _, sub = tool.partition(" ")
                    assert exe in scripts(), (stack, name, exe)
                    assert not sub or sub in subcommands, (stack, name, sub)
    dockerfile = (DOCKER / "Dockerfile").read_text()
    assert "ARG BASE=python:3.11-slim" in dockerfile and "USER 10001:0" in dockerfile
    assert f"--interval={HEALTH_INTERVAL_S}s" in dockerfile and "WPT_ALIVE_FILE" in dockerfile
    # the check's staleness is the one the loops are written for (cmdline/alive.py), in the
    # image and in the Kubernetes example's liveness probe alike
    from wpt_service.cmdline.alive import EVERY_S, STALE_S

    assert STALE_S >= 2 * EVERY_S
    probe = f")) -le {STALE_S}"
    assert probe in dockerfile and probe in (DOCKER / "kubernetes" / "wpt.yaml").read_text()


def test_zenoh_configs_are_json5_zenoh_accepts() -> None:
    import zenoh

    for name in ("router.json5", "client.json5", "ground.json5"):
        zenoh.Config.from_file(str(DOCKER / "zenoh" / name))  # raises if zenoh rejects it


def _kubernetes_validate(path: Path) -> subprocess.CompletedProcess:
    tool = Path(sys.executable).parent / "kubernetes-validate"  # the environment's own
    return subprocess.run([str(tool), "--strict", "--quiet", str(path)], capture_output=True,
                          text=True, timeout=120)  # fmt: skip


def test_the_kubernetes_example_is_valid_and_hardened(tmp_path: Path) -> None:
    """Validated offline against the Kubernetes API's own schemas (kubernetes-validate)."""
    path = DOCKER / "kubernetes" / "wpt.yaml"
    r = _kubernetes_validate(path)
    assert r.returncode == 0, r.stdout + r.stderr
    docs = [d for d in yaml.safe_load_all(path.read_text()) if d]
    kinds = {(d["kind"], d["metadata"]["name"]) for d in docs}
    assert {("Service", "wpt-router"), ("Job", "wpt-service")} <= kinds
    for d in docs:
        if d["kind"] not in ("Deployment", "Job"):
            continue
        pod = d["spec"]["template"]["spec"]
        assert pod["securityContext"]["runAsNonRoot"] is True
        for c in pod["containers"]:
            sc = c["securityContext"]
            assert sc["readOnlyRootFilesystem"] and not sc["allowPrivilegeEscalation"]
            assert sc["capabilities"]["drop"] == ["ALL"]
            assert any(m["mountPath"] == "/tmp" for m in c["volumeMounts"])
    # the validator is strict: a misspelt field fails (the check can fail)
    bad = tmp_path / "bad.yaml"
    bad.write_text(path.read_text().replace("readOnlyRootFilesystem", "readOnlyRootFileSystem"))
    assert _kubernetes_validate(bad).returncode != 0


# --- against a real engine --------------------------------------------------------------


def _no_engine() -> str | None:
    if shutil.which("docker") is None:
        return "no docker CLI"
    if subprocess.run(["docker", "info"], capture_output=True, timeout=30).returncode != 0:
        return "no Docker daemon (docker info fails)"
    if not _compose_commands():
        return "no Docker Compose (neither 'docker compose' nor 'docker-compose')"
    return None


def _compose_commands() -> list[list[str]]:
    """Every Compose installed: v2 (`docker compose`) and v1 (`docker-compose`)."""
    found = []
    v2 = subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30)
    if v2.returncode == 0:
        found.append(["docker", "compose"])
    if shutil.which("docker-compose"):
        found.append(["docker-compose"])
    return found


@pytest.fixture(scope="session")
def image(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The image built from this checkout (docker/build.sh), tagged by its revision."""
    reason = _no_engine()
    if reason is not None:
        pytest.skip(f"{reason}: run it where a Docker daemon and Compose are (docs/containers.md)")
    tag_file = tmp_path_factory.mktemp("image") / "tag"
    python = Path(sys.executable)
    r = subprocess.run(
        ["bash", str(DOCKER / "build.sh")],
        cwd=ROOT,
        env={**os.environ, "PYTHON": str(python), "TAG": str(tag_file)},
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return tag_file.read_text().strip()


def _docker(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout)


def _revision() -> str:
    return subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=ROOT,
                          capture_output=True, text=True).stdout.strip()  # fmt: skip


@pytest.mark.slow
def test_the_image_is_labelled_and_holds_no_pip_setuptools_or_apt_lists(image: str) -> None:
    labels = yaml.safe_load(_docker("inspect", "-f", "{{json .Config.Labels}}", image).stdout)
    assert labels["org.opencontainers.image.revision"].startswith(_revision())
    assert image == f"wpt:{labels['org.opencontainers.image.revision']}"  # tagged by it
    assert labels["org.opencontainers.image.licenses"] == "MIT"
    assert labels["org.opencontainers.image.version"]
    assert _docker("inspect", "-f", "{{.Config.User}}", image).stdout.strip() == "10001:0"
    r = _docker("run", "--rm", image, "sh", "-c",
                "python3 -c 'import pip' 2>/dev/null && echo HAS-PIP; "
                "python3 -c 'import setuptools' 2>/dev/null && echo HAS-SETUPTOOLS; "
                "ls /usr/share/python-wheels 2>/dev/null | grep . && echo HAS-WHEELS; "
                "ls /var/lib/apt/lists | grep -v '^partial$' | grep . && echo HAS-APT-LISTS; "
                "find / -xdev -name '*.deb' 2>/dev/null | grep . && echo HAS-DEBS; "
                "id -u")  # fmt: skip
    assert r.returncode == 0 and r.stdout.split()[-1] == "10001", r.stdout + r.stderr
    assert "HAS-" not in r.stdout, r.stdout


@pytest.mark.slow
def test_read_only_with_any_uid_and_no_capabilities_it_runs_without_compiling(
    image: str,
) -> None:
    for user in ("23456:0", "23456:23456"):  # OpenShift's random uid (group 0), any uid:gid
        r = _docker("run", "--rm", "--read-only", "--tmpfs", "/tmp", "--user", user,
                    "--cap-drop", "ALL", "--security-opt", "no-new-privileges", image,
                    "wpt", "simulate", "/missions/case_study.plan", "--duration", "1")  # fmt: skip
        assert "reached 0/6 in 1.0 s" in r.stdout, r.stdout + r.stderr
        assert "compiling" not in r.stderr and "Traceback" not in r.stderr, r.stderr
    # no writable /tmp at all: one line that says what to mount, exit 2
    r = _docker("run", "--rm", "--read-only", "--user", "23456:0", image, "wpt", "--version")
    assert r.returncode == 2 and "--tmpfs /tmp" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_logs_go_to_a_bind_mount_owned_by_the_uid_the_container_runs_as(
    image: str, tmp_path: Path
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    uid = os.getuid() if os.getuid() != 0 else 34567  # as root: a directory of another uid
    if os.getuid() == 0:
        os.chown(logs, uid, 0)
    r = _docker("run", "--rm", "--read-only", "--tmpfs", "/tmp", "--user", f"{uid}:0",
                "-v", f"{logs}:/logs", image, "wpt", "simulate", "/missions/case_study.plan",
                "--duration", "2", "--log", "/logs/flight.mcap")  # fmt: skip
    assert (logs / "flight.mcap").stat().st_size > 0, r.stdout + r.stderr


def _compose_up(cmd: list[str], stack: str, env: dict[str, str], *up: str) -> str:
    r = subprocess.run([*cmd, "-f", str(DOCKER / stack / "compose.yaml"), "up", *up],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, stack + r.stdout[-3000:] + r.stderr[-3000:]
    return r.stdout


def _compose_down(cmd: list[str], stack: str, env: dict[str, str]) -> None:
    subprocess.run([*cmd, "-f", str(DOCKER / stack / "compose.yaml"), "down", "-v"],
                   cwd=ROOT, env=env, capture_output=True, timeout=300)  # fmt: skip


def _compose_env(image: str, **more: str) -> dict[str, str]:
    return {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "WPT_IMAGE": image, **more}


@pytest.mark.slow
@pytest.mark.parametrize("stack", ["wpt-zenoh", "wpt-udp"])
def test_the_stack_flies_the_case_study_with_every_compose_installed(
    image: str, stack: str
) -> None:
    for cmd in _compose_commands():
        env = _compose_env(image)
        try:
            out = _compose_up(cmd, stack, env, "--exit-code-from", "service")
            assert "reached 6/6 in" in out, out[-2000:]
            assert "compiling kernels" not in out  # the image's cache was used
            # the logs are in the stack's own volume
            r = _docker("run", "--rm", "-v", f"{stack}_logs:/logs", image, "ls", "/logs")
            assert {"case_study.tlog", "case_study.json"} <= set(r.stdout.split()), r.stdout
        finally:
            _compose_down(cmd, stack, env)


def _bridge_gateway() -> str:
    """The host's own address on the engine's default bridge (this machine's namespace)."""
    import ipaddress
    import json

    r = _docker("network", "inspect", "bridge", "-f", "{{json .IPAM.Config}}")
    config = json.loads(r.stdout)[0]
    if config.get("Gateway"):
        return str(config["Gateway"])
    return str(next(ipaddress.ip_network(config["Subnet"]).hosts()))  # the engine's default


@pytest.mark.slow
def test_the_two_host_recipe_flies_with_a_ground_station_watching(image: str) -> None:
    """docker/wpt-vehicle and docker/wpt-ground as two hosts would run them, the "other host"
    being this one's address on the engine's bridge; a ground station on the host watches the
    simulator on its published UDP port (pymavlink, as MAVProxy)."""
    from pymavlink import mavutil

    cmd = _compose_commands()[-1]  # v1 where both are: the one operators have here
    host = _bridge_gateway()
    vehicle_env = _compose_env(image, WPT_PUBLISH_ADDRESS=host)
    ground_env = _compose_env(image, WPT_VEHICLE_HOST=host)
    try:
        _compose_up(cmd, "wpt-vehicle", vehicle_env, "-d")
        gcs = mavutil.mavlink_connection(f"udpout:{host}:14551", source_system=255)
        try:
            hb = None
            end = time.monotonic() + 60
            while hb is None and time.monotonic() < end:
                gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            assert hb is not None and hb.get_srcSystem() == 1, "no HEARTBEAT on 14551/udp"
            out = _compose_up(cmd, "wpt-ground", ground_env, "--exit-code-from", "service")
            assert "reached 6/6 in" in out, out[-2000:]
            gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
            pos = gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
            assert pos is not None  # still watching after the flight
        finally:
            gcs.close()
    finally:
        _compose_down(cmd, "wpt-ground", ground_env)
        _compose_down(cmd, "wpt-vehicle", vehicle_env)


def _health(name: str) -> str:
    return _docker("inspect", "-f", "{{.State.Health.Status}}", name).stdout.strip()


@pytest.fixture
def container() -> Iterator[str]:
    name = f"wpt-health-{os.getpid()}"
    yield name
    _docker("rm", "-f", name)


@pytest.mark.slow
def test_a_loop_that_stops_turns_the_container_unhealthy_within_three_checks(
    image: str, container: str
) -> None:
    r = _docker("run", "-d", "--name", container, "--read-only", "--tmpfs", "/tmp",
                "--user", "23456:0", image, "wpt-sim", "--mavlink", "127.0.0.1:14560",
                "--duration", "900")  # fmt: skip
    assert r.returncode == 0, r.stderr
    end = time.monotonic() + 30 + 2 * HEALTH_INTERVAL_S  # the start period, then checks
    while _health(container) != "healthy" and time.monotonic() < end:
        time.sleep(1)
    assert _health(container) == "healthy"
    _docker("kill", "--signal", "STOP", container)  # the loop stops; the process stays
    stopped = time.monotonic()
    while _health(container) != "unhealthy" and time.monotonic() < stopped + 4 * HEALTH_INTERVAL_S:
        time.sleep(1)
    took = time.monotonic() - stopped
    assert _health(container) == "unhealthy"
    assert took <= 3 * HEALTH_INTERVAL_S + 2, took
