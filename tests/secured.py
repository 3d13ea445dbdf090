"""The shipped secured Zenoh deployment (config/zenoh/secure-router.json5, secure-client.json5)
on a free loopback port, with certificates made by `wpt keys certs` for this run: shared by
tests/test_security.py and benchmarks/bench_secure.py."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from tests.conftest import ROOT, WPT, free_tcp_port

CONFIG = ROOT / "config" / "zenoh"
IDENTITIES = ("vehicle-1", "service-1", "vehicle-2", "service-2", "ground-station", "stranger")


class Deployment:
    """The shipped configurations with this run's certificates (in `tmp`/pki) and port."""

    def __init__(self, tmp: Path) -> None:
        self.tmp, self.port = tmp, free_tcp_port()
        clients = [a for name in IDENTITIES for a in ("--client", name)]
        made = subprocess.run(
            [*WPT, "keys", "certs", str(tmp / "pki"), *clients],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert made.returncode == 0, made.stderr
        self.router_config = self._copy("secure-router.json5", "router.json5")

    def _copy(self, shipped: str, name: str, identity: str = "service-1") -> Path:
        text = (CONFIG / shipped).read_text()
        text = text.replace('"pki/', f'"{self.tmp}/pki/').replace("7447", str(self.port))
        text = re.sub(r"pki/service-1\.(key|pem)", rf"pki/{identity}.\1", text)
        p = self.tmp / name
        p.write_text(text)
        return p

    def client(self, identity: str, edit: dict[str, str] | None = None) -> Path:
        """secure-client.json5 for `identity`; `edit` replaces text in it (a stranger's)."""
        p = self._copy("secure-client.json5", f"{identity}.json5", identity)
        if edit:
            text = p.read_text()
            for old, new in edit.items():
                assert old in text, old
                text = text.replace(old, new)
            p.write_text(text)
        return p
