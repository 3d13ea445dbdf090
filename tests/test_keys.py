"""Keys handled like keys (docs/security.md): `wpt keys new` and `wpt keys certs` write secrets
only their owner can read, every reader refuses a secret other users can read (as ssh
refuses an unprotected private key), and a link that peers beyond this host can reach says
so at start when it is not signed. No secret is ever printed."""

from __future__ import annotations

import json
import stat
import subprocess
from pathlib import Path

import pytest

from tests.conftest import ROOT, WPT, WPT_SIM, free_udp_port
from wpt_service.links.udp import UdpTransport, exposure_of
from wpt_service.links.zenoh_link import config_exposure, make_config
from wpt_service.wire.keyfiles import (
    OpenSecretError,
    check_private,
    load_signing_key,
    unsigned_exposure,
)


def wpt(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([*WPT, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_keys_new_writes_32_random_bytes_readable_by_the_owner_alone(tmp_path: Path) -> None:
    a, b = tmp_path / "a.key", tmp_path / "b.key"
    ra, rb = wpt("keys", "new", str(a)), wpt("keys", "new", str(b))
    assert ra.returncode == 0 and rb.returncode == 0, ra.stderr + rb.stderr
    assert a.stat().st_size == 32 and mode(a) == 0o600
    assert a.read_bytes() != b.read_bytes()
    assert a.read_bytes().hex() not in ra.stdout + ra.stderr  # the key is never printed
    assert load_signing_key(a) == a.read_bytes()


def test_keys_new_keeps_an_existing_file_unless_forced(tmp_path: Path) -> None:
    key = tmp_path / "k"
    key.write_bytes(b"x" * 32)
    r = wpt("keys", "new", str(key))
    assert r.returncode == 2 and f"{key}: exists; keeping it" in r.stderr
    assert key.read_bytes() == b"x" * 32
    key.chmod(0o644)
    assert wpt("keys", "new", str(key), "--force").returncode == 0
    assert key.read_bytes() != b"x" * 32 and mode(key) == 0o600  # the old mode is not kept


@pytest.mark.parametrize("bits", [0o644, 0o640, 0o604, 0o620])
def test_a_signing_key_open_to_others_is_refused_with_one_line(tmp_path: Path, bits: int) -> None:
    key = tmp_path / "key"
    key.write_bytes(b"k" * 32)
    key.chmod(bits)
    with pytest.raises(OpenSecretError, match=rf"mode {bits:04o}.*chmod 600 {key}"):
        load_signing_key(key)
    key.chmod(0o400)
    assert load_signing_key(key) == b"k" * 32


def test_wpt_and_wpt_sim_refuse_an_open_signing_key_before_anything_is_sent(
    tmp_path: Path,
) -> None:
    key = tmp_path / "key"
    key.write_text("correct horse battery staple\n")
    key.chmod(0o644)
    case = str(ROOT / "missions" / "case_study.plan")
    for cmd in (
        [*WPT, "upload", case, "--connect", "udpout:127.0.0.1:9", "--signing-key", str(key)],
        [*WPT_SIM, "--mavlink", f"127.0.0.1:{free_udp_port()}", "--signing-key", str(key)],
    ):
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stdout + r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "other users can read or write it (mode 0644)" in lines[0]
        assert "correct horse" not in r.stdout + r.stderr


def test_keys_certs_makes_a_ca_and_certificates_it_signed(tmp_path: Path) -> None:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    out = tmp_path / "pki"
    r = wpt("keys", "certs", str(out), "--client", "service-a", "--client", "gcs")
    assert r.returncode == 0, r.stderr
    ca = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    for name in ("router", "service-a", "gcs"):
        cert = x509.load_pem_x509_certificate((out / f"{name}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        assert cn == name
        assert mode(out / f"{name}.key") == 0o600
        check_private(out / f"{name}.key", "TLS private key")
    router = x509.load_pem_x509_certificate((out / "router.pem").read_bytes())
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "localhost" in san.get_values_for_type(x509.DNSName)
    assert mode(out / "ca.key") == 0o600
    # nothing replaced without --force
    again = wpt("keys", "certs", str(out))
    assert again.returncode == 2 and "exists; keeping it" in again.stderr
    assert "PRIVATE KEY" not in r.stdout + again.stdout


def _zenoh_config(tmp_path: Path, body: dict, file_mode: int) -> Path:
    p = tmp_path / "z.json5"
    p.write_text(
        json.dumps({"mode": "client", "scouting": {"multicast": {"enabled": False}}, **body})
    )
    p.chmod(file_mode)
    return p


def test_a_zenoh_config_with_a_password_others_can_read_is_refused(tmp_path: Path) -> None:
    auth = {"transport": {"auth": {"usrpwd": {"user": "service", "password": "s-secret"}}}}
    with pytest.raises(OpenSecretError, match=r"Zenoh config holding a secret .*mode 0644"):
        make_config(_zenoh_config(tmp_path, auth, 0o644))
    make_config(_zenoh_config(tmp_path, auth, 0o600))


def test_a_zenoh_config_naming_a_private_key_others_can_read_is_refused(tmp_path: Path) -> None:
    key = tmp_path / "router.key"
    key.write_text("-----BEGIN PRIVATE KEY-----\n")
    key.chmod(0o644)
    tls = {"transport": {"link": {"tls": {"connect_private_key": str(key)}}}}
    cfg = _zenoh_config(tmp_path, tls, 0o644)  # the config itself holds no secret
    with pytest.raises(OpenSecretError, match=r"TLS private key \(transport/link/tls/connect"):
        make_config(cfg)
    r = wpt("clear", "--connect", "zenoh:x", "--zenoh-config", str(cfg))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_exposure_is_what_reaches_beyond_this_host() -> None:
    assert UdpTransport(bind=("127.0.0.1", 0)).exposure is None
    assert UdpTransport(target=("127.0.0.1", 9)).exposure is None
    # the addresses judged without binding them (tests bind loopback alone)
    assert exposure_of([("0.0.0.0", 14550)]) == "0.0.0.0:14550"
    assert exposure_of([("127.0.0.1", 1), ("10.1.2.3", 9)]) == "10.1.2.3:9"
    assert exposure_of([("localhost", 1)]) is None
    assert config_exposure(make_config(listen=["tcp/127.0.0.1:7447"])) is None
    far = config_exposure(make_config(listen=["tcp/0.0.0.0:7447"], connect=["tls/[::1]:1"]))
    assert far == "tcp/0.0.0.0:7447"
    assert unsigned_exposure("0.0.0.0:1", signed=True) is None
    assert unsigned_exposure(None, signed=False) is None
    assert "MAVLink signing is off" in unsigned_exposure("0.0.0.0:1", signed=False)


def test_wpt_sim_reachable_beyond_the_host_without_signing_warns_once(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    """wpt-sim in this process, bound to loopback, with the link made to say it reaches beyond
    the host (as a bind on 0.0.0.0 would: tests bind 127.0.0.1 alone)."""
    from sim_vehicle.cli import main

    monkeypatch.setattr(UdpTransport, "exposure", property(lambda self: "0.0.0.0:14550"))
    key = tmp_path / "key"
    assert wpt("keys", "new", str(key)).returncode == 0
    for extra, warned in (([], 1), (["--signing-key", str(key)], 0)):
        args = ["--mavlink", f"127.0.0.1:{free_udp_port()}", "--duration", "0.5", "--speed", "10"]
        assert main([*args, *extra]) == 0
        err = capsys.readouterr().err
        assert err.count("reachable beyond this host (0.0.0.0:14550)") == warned, err
        assert err.count("MAVLink signing is off") == warned, err


def test_a_signed_flight_leaves_its_key_in_no_output_json_or_tlog(tmp_path: Path) -> None:
    from tests.conftest import start_sim

    key = tmp_path / "vehicle.key"
    assert wpt("keys", "new", str(key)).returncode == 0
    secret = key.read_bytes()
    sim = start_sim("--signing-key", str(key), "--lockstep", "--u0", "1.5")
    tlog, summary = tmp_path / "f.tlog", tmp_path / "f.json"
    try:
        r = wpt(
            "run",
            "--connect",
            sim.url,
            "--signing-key",
            str(key),
            "--mission",
            str(ROOT / "missions" / "case_study.plan"),
            "--log",
            str(tlog),
            "--json",
            str(summary),
        )
    finally:
        out = sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    assert tlog.stat().st_size > 100_000
    for blob in (tlog.read_bytes(), summary.read_bytes(), (r.stdout + r.stderr + out).encode()):
        assert secret not in blob and secret.hex().encode() not in blob


def test_keys_certs_into_a_directory_it_cannot_make_says_so(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = wpt("keys", "certs", str(blocker / "pki"))
    assert r.returncode == 2 and f"{blocker / 'pki'}: cannot create" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_the_image_build_context_leaves_keys_out() -> None:
    """The build context is an allow-list of source folders; a key left inside one of them
    (a developer's pki/, a *.key) is excluded all the same (docs/security.md)."""
    lines = (ROOT / ".dockerignore").read_text().splitlines()
    assert lines[lines.index("*") + 1].startswith("!"), "an allow-list after '*'"
    assert "**/*.key" in lines and "**/pki/" in lines
    last_allow = max(i for i, line in enumerate(lines) if line.startswith("!"))
    assert lines.index("**/*.key") > last_allow  # after the allow-list, so it wins


@pytest.mark.integration
def test_a_heartbeat_wait_that_fails_on_signing_says_so(tmp_path: Path) -> None:
    """A vehicle that signs ignores a client with another key or none, so nothing comes back:
    the error says what usually causes that; frames that come but fail the check are named."""
    from tests.conftest import start_sim

    keys = {}
    for name in ("vehicle", "other"):
        keys[name] = tmp_path / f"{name}.key"
        assert wpt("keys", "new", str(keys[name])).returncode == 0
    mission = str(ROOT / "missions" / "case_study.plan")
    signing = start_sim("--signing-key", str(keys["vehicle"]))
    try:
        for key, expected in (
            (["--signing-key", str(keys["other"])], "check that --signing-key is the vehicle's"),
            ([], "ignores a client without its key: --signing-key FILE"),
        ):
            r = wpt("upload", mission, "--connect", signing.url, "--timeout", "2", *key)
            assert r.returncode == 3 and "no HEARTBEAT" in r.stderr, r.stderr
            assert expected in r.stderr, r.stderr
    finally:
        signing.stop()
    plain = start_sim()
    try:
        r = wpt("upload", mission, "--connect", plain.url, "--timeout", "2",
                "--signing-key", str(keys["other"]))  # fmt: skip
        assert r.returncode == 3, r.stderr
        assert "frames came whose signature does not check with --signing-key" in r.stderr
    finally:
        plain.stop()
