"""Who may say what on a fleet's zenoh network (multi-host deployments).

Every process authenticates to the router with a user name and password (zenoh's
usrpwd authentication; the router keeps the dictionary). The router's access
control then enforces the fleet's roles:

- only the ground station (user ``gs``) and the fleet's agents may query an agent's
  ``plan`` and ``command`` (the agents hand a mission over to a restarted peer);
- agent ``uav<i>`` publishes, declares queryables and liveliness only under its own
  ``uav/<i>/`` key space (and the mission's events and capture orders);
- the simulator (user ``sim``) publishes only under ``sim/``.

With a ``tls/`` listen endpoint the links are TLS, and mutual: the fleet's own CA
(:mod:`protocol.tls_certificates`) signs the router's certificate and one per process.

``write_fleet_security`` writes the router's zenoh configuration, the password
dictionary, the certificates and one settings file per process (docs/security.md).
"""
from __future__ import annotations

import json
import secrets
from pathlib import Path

import yaml

PUBLISHING = ["put", "delete", "declare_queryable", "liveliness_token"]


def acl(fleet: str, agents: list[int]) -> dict:
    root = f"mc/{fleet}"
    rules = [{"id": "commands", "permission": "deny", "flows": ["ingress"], "messages": ["query"],
              "key_exprs": [f"{root}/uav/*/plan", f"{root}/uav/*/command"]},
             {"id": "sim-space", "permission": "deny", "flows": ["ingress"], "messages": PUBLISHING,
              "key_exprs": [f"{root}/uav/**", f"{root}/mission/**", f"{root}/alive/agent/**"]}]
    subjects = [{"id": "sim", "usernames": ["sim"]}]
    policies = [{"rules": ["commands", "sim-space"], "subjects": ["sim"]}]
    for i in agents:
        others = [j for j in agents if j != i]
        if not others:
            continue
        rules.append({"id": f"not-uav{i}", "permission": "deny", "flows": ["ingress"], "messages": PUBLISHING,
                      "key_exprs": [f"{root}/uav/{j}/**" for j in others]
                      + [f"{root}/alive/agent/{j}" for j in others]})
        subjects.append({"id": f"uav{i}", "usernames": [f"uav{i}"]})
        policies.append({"rules": [f"not-uav{i}"], "subjects": [f"uav{i}"]})
    return {"enabled": True, "default_permission": "allow", "rules": rules, "subjects": subjects,
            "policies": policies}


def _tls_files(out: Path, users: list[str], listen: str, router_hosts: list[str]) -> dict[str, Path]:
    from .errors import ConfigError
    from .tls_certificates import write_fleet_certificates
    host = listen.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    hosts = list(router_hosts) or ([] if host in ("0.0.0.0", "::") else [host])
    if not hosts:
        raise ConfigError(f"{listen}: name the address(es) the clients reach the router at (--router-host)")
    return write_fleet_certificates(out / "tls", users, hosts)


def write_fleet_security(out_dir: str | Path, fleet: str, agents: list[int], listen: str,
                         router_hosts: list[str] = ()) -> dict[str, Path]:
    """Passwords, the router's zenoh configuration, TLS certificates for a ``tls/``
    endpoint and a settings file per process; the paths by name (router, gs, sim, uav<i>)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    users = ["gs", "sim", *(f"uav{i}" for i in agents)]
    tls = _tls_files(out, users, listen, router_hosts) if listen.startswith("tls/") else {}
    passwords = {u: secrets.token_urlsafe(18) for u in users}
    dictionary = out / "zenoh_users.txt"
    dictionary.write_text("".join(f"{u}:{p}\n" for u, p in passwords.items()))
    dictionary.chmod(0o600)
    router = out / "router.json5"
    transport = {"auth": {"usrpwd": {"dictionary_file": str(dictionary.resolve())}}}
    if tls:
        transport["link"] = {"tls": {"root_ca_certificate": str(tls["ca"].resolve()),
                                     "listen_certificate": str(tls["router"].resolve()),
                                     "listen_private_key": str(tls["router_key"].resolve()), "enable_mtls": True}}
    router.write_text(json.dumps({"mode": "router", "listen": {"endpoints": [listen]}, "transport": transport,
                                  "access_control": acl(fleet, agents)}, indent=2))
    paths = {"router": router}
    for u, p in passwords.items():
        secret = out / f"{u}.password"
        secret.write_text(p + "\n")
        secret.chmod(0o600)
        settings = out / f"{u}.yaml"
        bus = {"user": u, "password_file": str(secret.resolve())}
        if tls:
            bus.update(tls_ca_file=str(tls["ca"].resolve()), tls_cert_file=str(tls[u].resolve()),
                       tls_key_file=str(tls[f"{u}_key"].resolve()))
        settings.write_text(yaml.safe_dump({"fleet": fleet, "bus": bus}))
        paths[u] = settings
    return paths


def read_password(path: str | Path) -> str:
    from .errors import ConfigError
    try:
        return Path(path).read_text().strip()
    except OSError as exc:
        raise ConfigError(f"zenoh password file {path}: {exc.strerror}") from None
