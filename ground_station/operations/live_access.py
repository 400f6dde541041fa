"""Who may see and act on the live view: bearer tokens with a name and a role.

On loopback with no tokens file, the page is the local operator's. Listening on any
other address needs TLS and a tokens file (``mc-gs secure-fleet`` writes one with an
operator's and a viewer's token). A viewer sees everything and may do nothing.
"""
from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
from dataclasses import dataclass
from pathlib import Path

from protocol.errors import ConfigError

ROLES = ("operator", "viewer")
COOKIE = "mc_token"


@dataclass(frozen=True)
class Token:
    name: str
    role: str

    @property
    def may_act(self) -> bool:
        return self.role == "operator"


LOCAL_OPERATOR = Token("local operator", "operator")


@dataclass(frozen=True)
class Access:
    """The tokens the server knows (secret -> token); none: the local operator's page."""
    tokens: tuple[tuple[str, Token], ...] = ()

    @property
    def open(self) -> bool:
        return not self.tokens

    def who(self, secret: str | None) -> Token | None:
        """The token a request presents, or None (no token, or a wrong one)."""
        if self.open:
            return LOCAL_OPERATOR
        if not secret:
            return None
        found = None
        for known, token in self.tokens:          # compare with every one: no early exit to time
            if hmac.compare_digest(known.encode(), secret.encode()):
                found = token
        return found


def load_tokens(path: str | Path) -> Access:
    """A tokens file: ``{"tokens": [{"name", "role", "token"}, ...]}``."""
    try:
        doc = json.loads(Path(path).read_text())
        entries = doc["tokens"]
        tokens = []
        for i, e in enumerate(entries):
            if e.get("role") not in ROLES:
                raise ConfigError(f"tokens file {path}: tokens[{i}].role must be one of {', '.join(ROLES)}")
            if not isinstance(e.get("token"), str) or len(e["token"]) < 16:
                raise ConfigError(f"tokens file {path}: tokens[{i}].token must be a string of 16 characters or more")
            tokens.append((e["token"], Token(str(e.get("name") or e["role"]), e["role"])))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"tokens file {path}: {exc}") from None
    if not tokens:
        raise ConfigError(f"tokens file {path}: no tokens")
    return Access(tuple(tokens))


def write_tokens(path: str | Path, names: dict[str, str]) -> dict[str, str]:
    """A new tokens file (owner-only) with a fresh secret for each name -> role; the secrets by name."""
    secrets_by_name = {name: secrets.token_urlsafe(24) for name in names}
    doc = {"tokens": [{"name": n, "role": r, "token": secrets_by_name[n]} for n, r in names.items()]}
    p = Path(path)
    p.touch(mode=0o600)
    p.chmod(0o600)
    p.write_text(json.dumps(doc, indent=1) + "\n")
    return secrets_by_name


def is_loopback_host(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_listen(host: str, tls: bool, access: Access) -> None:
    """Beyond loopback only with TLS and tokens."""
    if is_loopback_host(host):
        return
    missing = [what for what, ok in (("TLS (--tls-cert, --tls-key)", tls), ("tokens (--tokens)", not access.open))
               if not ok]
    if missing:
        raise ConfigError(f"--http {host}: listening beyond loopback needs {' and '.join(missing)}; "
                          "mc-gs secure-fleet writes both (docs/live_view.md)")


def parse_http(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 in brackets)."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536 or not host:
        raise ConfigError(f"--http {text!r}: expected HOST:PORT, for example 127.0.0.1:8470")
    return host.strip("[]"), int(port)


def write_live_view_access(out_dir: str | Path, hosts: list[str], gs_settings: Path) -> dict[str, Path]:
    """The live view's tokens (an operator's and a viewer's) and its HTTPS certificate for
    ``hosts``, signed by a CA of its own, added to the ground station's settings file."""
    import yaml

    from protocol.tls_certificates import write_fleet_certificates
    out = Path(out_dir)
    tls = write_fleet_certificates(out / "live_view_tls", [], hosts, server="live_view")
    tokens = out / "live_view_tokens.json"
    write_tokens(tokens, {"operator": "operator", "viewer": "viewer"})
    settings = yaml.safe_load(gs_settings.read_text()) or {}
    settings["live_view"] = {"tokens_file": str(tokens.resolve()), "tls_cert_file": str(tls["live_view"].resolve()),
                             "tls_key_file": str(tls["live_view_key"].resolve())}
    gs_settings.write_text(yaml.safe_dump(settings))
    return {"tokens": tokens, "ca": tls["ca"]}
