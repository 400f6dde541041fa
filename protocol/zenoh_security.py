"""Who may say what on a fleet's zenoh network (multi-host deployments).

Every process authenticates to the router with a user name and password (zenoh's
usrpwd authentication; the router keeps the dictionary). The router's access
control then enforces the fleet's roles:

an allow-list, everything not on it denied (:func:`acl`):

- only the ground station (user ``gs``) and the fleet's agents may query an agent's
  ``plan``, ``command`` and ``history`` (the agents hand a mission over to a restarted
  peer);
- agent ``uav<i>`` publishes, declares queryables and liveliness only under its own
  ``uav/<i>/`` key space (and the mission's events and capture orders), and hears only
  its own sensors under ``sim/uav/<i>/``;
- the simulator (user ``sim``) publishes only under ``sim/``, and hears nothing.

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

DECLARATIONS = ["declare_subscriber", "declare_queryable"]     # what a client learns of others (matching)
LIVELINESS = ["declare_liveliness_subscriber", "liveliness_query"]


def _allow(rule_id: str, flow: str, messages: list[str], keys: list[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": keys}


def acl(fleet: str, agents: list[int]) -> dict:
    """An allow-list: each role may send and receive only what it needs; everything else,
    any other fleet's keys included, is denied."""
    r = f"mc/{fleet}"
    agent_queries = [f"{r}/uav/*/plan", f"{r}/uav/*/command", f"{r}/uav/*/history"]
    every = [f"{r}/**"]
    rules = [
        _allow("see-declarations", "egress", DECLARATIONS, every),
        _allow("watch-liveliness", "ingress", LIVELINESS, [f"{r}/alive/**"]),
        _allow("hear-liveliness", "egress", ["liveliness_token"], [f"{r}/alive/**"]),
        # the ground station: follows the agents and the mission, queries plans, commands, histories
        _allow("gs-listens", "ingress", ["declare_subscriber"],
               [f"{r}/uav/*/state", f"{r}/uav/*/status", f"{r}/mission/events"]),
        _allow("gs-hears", "egress", ["put"], [f"{r}/uav/*/state", f"{r}/uav/*/status", f"{r}/mission/events"]),
        _allow("gs-asks", "ingress", ["query"], agent_queries),
        _allow("gs-answered", "egress", ["reply"], agent_queries),
        _allow("gs-alive", "ingress", ["liveliness_token"], [f"{r}/alive/gs/**"]),
        # the simulator: speaks only for the sensors it simulates
        _allow("sim-speaks", "ingress", ["put"], [f"{r}/sim/**"]),
        _allow("sim-alive", "ingress", ["liveliness_token"], [f"{r}/alive/sim/**"]),
        # ... and, in lockstep, waits for the visions' answers to its frames
        _allow("sim-awaits", "ingress", ["declare_subscriber"], [f"{r}/uav/*/features", f"{r}/uav/*/relative_fix"]),
        _allow("sim-answered", "egress", ["put"], [f"{r}/uav/*/features", f"{r}/uav/*/relative_fix"]),
    ]
    subjects = [{"id": "gs", "usernames": ["gs"]}, {"id": "sim", "usernames": ["sim"]}]
    shared = ["see-declarations", "watch-liveliness", "hear-liveliness"]
    policies = [{"rules": shared + [x["id"] for x in rules if x["id"].startswith("gs-")], "subjects": ["gs"]},
                {"rules": shared + [x["id"] for x in rules if x["id"].startswith("sim-")], "subjects": ["sim"]}]
    for i in agents:
        own = f"{r}/uav/{i}"
        mine = [
            _allow(f"uav{i}-speaks", "ingress", ["put"], [f"{own}/state", f"{own}/status", f"{own}/prediction",
                                                         f"{own}/features", f"{own}/relative_fix",
                                                         f"{r}/mission/events", f"{r}/mission/capture"]),
            _allow(f"uav{i}-serves", "ingress", ["declare_queryable", "reply"],
                   [f"{own}/plan", f"{own}/command", f"{own}/history"]),
            _allow(f"uav{i}-asked", "egress", ["query"], [f"{own}/plan", f"{own}/command", f"{own}/history"]),
            _allow(f"uav{i}-listens", "ingress", ["declare_subscriber"],
                   [f"{r}/uav/*/state", f"{r}/uav/*/prediction", f"{r}/uav/*/features", f"{r}/mission/capture",
                    f"{own}/relative_fix", f"{r}/sim/uav/{i}/**"]),
            _allow(f"uav{i}-hears", "egress", ["put"],
                   [f"{r}/uav/*/state", f"{r}/uav/*/prediction", f"{r}/uav/*/features", f"{r}/mission/capture",
                    f"{own}/relative_fix", f"{r}/sim/uav/{i}/**"]),
            _allow(f"uav{i}-asks", "ingress", ["query"], agent_queries),      # a mission handed to a peer
            _allow(f"uav{i}-answered", "egress", ["reply"], agent_queries),
            _allow(f"uav{i}-alive", "ingress", ["liveliness_token"], [f"{r}/alive/agent/{i}", f"{r}/alive/vision/{i}"]),
        ]
        rules += mine
        subjects.append({"id": f"uav{i}", "usernames": [f"uav{i}"]})
        policies.append({"rules": shared + [x["id"] for x in mine], "subjects": [f"uav{i}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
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
