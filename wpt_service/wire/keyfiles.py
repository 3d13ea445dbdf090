"""Files that hold secrets: MAVLink signing keys, TLS private keys, Zenoh passwords.

A secret that other users can read is no longer a secret, so one open to them is refused
with one line, as OpenSSH refuses a private key open to others ("UNPROTECTED PRIVATE KEY
FILE", ssh(1), FILES): the file must be readable by its owner alone (mode 0600 or 0400).
New secrets are written so from the start: created with mode 0600 and never over an
existing file unless asked. The secret itself is never printed.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path

from wpt_service.wire.codec import LinkError

#: bytes of a MAVLink 2 signing key (the MAVLink signing spec: a 32-byte secret key)
SIGNING_KEY_BYTES = 32
#: permission bits a secret may not have: any for the group or for others
OPEN_TO_OTHERS = 0o077


class OpenSecretError(LinkError):
    """A secret's file that other users can read or write (or a secret that is missing)."""


def check_private(path: str | Path, what: str) -> None:
    """Refuse `path` (a `what`: "signing key", "TLS private key", ...) if anyone but its
    owner may read or write it. A file that cannot be read is named as such."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise OpenSecretError(f"{what} {path}: cannot read: {exc.strerror or exc}") from None
    mode = stat.S_IMODE(st.st_mode)
    if stat.S_ISREG(st.st_mode) and mode & OPEN_TO_OTHERS:
        raise OpenSecretError(
            f"{what} {path}: other users can read or write it (mode {mode:04o}): "
            f"`chmod 600 {path}`, as ssh asks of a private key"
        )


def write_private(path: str | Path, data: bytes, overwrite: bool = False) -> Path:
    """Write `data` to a new file of mode 0600 (whatever the umask); an existing file is
    kept unless `overwrite`."""
    p = Path(path)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(p, flags, 0o600)
    except FileExistsError:
        raise OpenSecretError(f"{p}: exists; keeping it (--force replaces it)") from None
    except OSError as exc:
        raise OpenSecretError(f"{p}: cannot write: {exc.strerror or exc}") from None
    try:
        os.fchmod(fd, 0o600)  # an existing file replaced keeps its mode otherwise
        os.write(fd, data)
    finally:
        os.close(fd)
    return p


def new_signing_key(path: str | Path, overwrite: bool = False) -> Path:
    """A fresh random 32-byte MAVLink signing key (from the OS's CSPRNG) in a 0600 file."""
    return write_private(path, secrets.token_bytes(SIGNING_KEY_BYTES), overwrite)


def load_signing_key(path: str | Path) -> bytes:
    """A 32-byte MAVLink 2 secret key from a file only its owner can read: the file's bytes
    if it holds exactly 32, else the SHA-256 of its text (a passphrase, as MAVProxy derives
    keys from passphrases)."""
    check_private(path, "signing key")
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise OpenSecretError(f"signing key {path}: cannot read: {exc.strerror or exc}") from None
    if len(data) == SIGNING_KEY_BYTES:
        return data
    text = data.strip()
    if not text:
        raise OpenSecretError(f"{path}: empty signing key file")
    return hashlib.sha256(text).digest()


#: Zenoh configuration keys that name a file holding a secret (zenoh's DEFAULT_CONFIG.json5)
ZENOH_SECRET_FILES = {
    "transport/link/tls/listen_private_key": "TLS private key",
    "transport/link/tls/connect_private_key": "TLS private key",
    "transport/auth/usrpwd/dictionary_file": "Zenoh password file",
    "transport/auth/pubkey/private_key_file": "Zenoh private key",
}
#: keys whose value is a secret written into the configuration file itself
ZENOH_INLINE_SECRETS = (
    "transport/link/tls/listen_private_key_base64",
    "transport/link/tls/connect_private_key_base64",
    "transport/auth/usrpwd/password",
    "transport/auth/pubkey/private_key_pem",
)


def check_zenoh_secrets(config_file: str | Path, get: Callable[[str], object]) -> None:
    """Refuse a Zenoh configuration whose secrets other users can read: the files it names
    for them, and the file itself where it holds one (a password, an inline key). `get`
    reads a key's value from the loaded configuration (None where unset)."""
    for key, what in ZENOH_SECRET_FILES.items():
        path = get(key)
        if isinstance(path, str) and path:
            check_private(path, f"{what} ({key} in {config_file})")
    inline = [key for key in ZENOH_INLINE_SECRETS if get(key)]
    if inline:
        check_private(config_file, f"Zenoh config holding a secret ({inline[0]})")


def unsigned_exposure(exposure: str | None, signed: bool) -> str | None:
    """The one line a link without MAVLink signing that peers beyond this host can reach
    prints at start (None: signed, or loopback alone): any of them may send it commands."""
    if signed or exposure is None:
        return None
    return (
        f"the link is reachable beyond this host ({exposure}) and MAVLink signing is off: "
        "anyone who reaches it can command the vehicle (--signing-key FILE; `wpt keys new`; "
        "docs/security.md)"
    )
