"""MAVLink 2 message signing between an agent and its autopilot: one 32-byte secret
per fleet (or per vehicle), read from a file of 64 hex digits. With a key, every
message sent is signed and every message received must carry a valid signature;
unsigned or wrongly signed ones are dropped (and counted by the receiver)."""
from __future__ import annotations

import secrets
import time
from pathlib import Path

from .errors import ConfigError

KEY_BYTES = 32
_EPOCH_2015_S = 1420070400


def load_signing_key(path: str | Path) -> bytes:
    try:
        text = Path(path).read_text().strip()
    except OSError as exc:
        raise ConfigError(f"MAVLink signing key {path}: {exc.strerror}") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise ConfigError(f"MAVLink signing key {path}: not hexadecimal") from None
    if len(key) != KEY_BYTES:
        raise ConfigError(f"MAVLink signing key {path}: {len(key)} bytes, expected {KEY_BYTES}")
    return key


def write_signing_key(path: str | Path) -> bytes:
    """A new random key, written as hex readable by its owner only."""
    key = secrets.token_bytes(KEY_BYTES)
    p = Path(path)
    p.write_text(key.hex() + "\n")
    p.chmod(0o600)
    return key


def enable_signing(mav, key: bytes, link_id: int = 0) -> None:
    """Sign everything ``mav`` (a pymavlink MAVLink object) sends; accept only
    correctly signed messages."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.allow_unsigned_callback = None
    mav.signing.link_id = link_id
    mav.signing.timestamp = signing_now()
    send = mav.send

    def send_on_the_clock(msg, *args, **kwargs):
        # pymavlink only adds 10 us a message: a long-lived sender would fall behind the
        # clock, and a receiver that starts later refuses a stream over a minute old
        mav.signing.timestamp = max(mav.signing.timestamp, signing_now())
        return send(msg, *args, **kwargs)
    mav.send = send_on_the_clock


def signing_now() -> int:
    """The signing timestamp of now: 10 us units since 2015-01-01 (MAVLink 2)."""
    return int((max(time.time(), _EPOCH_2015_S) - _EPOCH_2015_S) * 100_000)
