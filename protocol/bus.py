"""The zenoh layer shared by every process.

:func:`zenoh_config` maps the common options onto a zenoh configuration with two
presets; :class:`Bus` wraps one session with typed publishers and subscribers whose
callbacks only enqueue bytes: decoding and the handler run on the bus's own thread,
so a slow handler never stalls zenoh's delivery.
"""
from __future__ import annotations

import json
import logging
import queue
import threading
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Generic, TypeVar

import zenoh

from . import codec
from .errors import ConfigError, ProtocolError

log = logging.getLogger(__name__)
M = TypeVar("M")
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class ZenohOptions:
    """The common zenoh options of every process (``--zenoh-config``, ``--connect``...)."""
    preset: str = "local"                 # local | multi-host
    mode: str | None = None               # peer | client | router; preset decides if None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    lease_ms: int | None = None
    user: str = ""                        # usrpwd authentication to the router
    password: str = ""
    tls_ca_file: str = ""                 # TLS: the CA that signed the router's certificate
    tls_cert_file: str = ""               # this process's certificate and key (mutual TLS)
    tls_key_file: str = ""


def zenoh_config(opts: ZenohOptions) -> zenoh.Config:
    """Build a zenoh configuration.

    ``local``: everything on 127.0.0.1, explicit listen endpoints (none unless given),
    multicast and gossip scouting off; by default a client of the router at
    127.0.0.1:7447 that waits for it and reconnects by itself when it comes back
    (peers connected only through a router do not hear each other with gossip off).
    ``multi-host``: clients of the router(s) given with ``--connect``.
    A ``--zenoh-config`` file is the starting point; the options override it.
    """
    if opts.preset not in ("local", "multi-host"):
        raise ConfigError(f"--preset: unknown preset {opts.preset!r} (local, multi-host)")
    if opts.config_file:
        try:
            conf = zenoh.Config.from_file(str(Path(opts.config_file)))
        except Exception as exc:
            raise ConfigError(f"--zenoh-config {opts.config_file}: {exc}") from None
    else:
        conf = zenoh.Config()
    mode = opts.mode or ("peer" if opts.listen else "client")
    connect = list(opts.connect)
    if opts.preset == "multi-host" and not connect and mode != "router":
        raise ConfigError("the multi-host preset needs --connect with the router's address")
    if not connect and mode != "router" and not opts.config_file:
        connect = [DEFAULT_ROUTER]
    if opts.preset == "local":
        for ep in [*connect, *opts.listen]:
            if not _is_loopback(ep):
                raise ConfigError(f"endpoint {ep}: the local preset stays on 127.0.0.1 "
                                  "(use --preset multi-host)")
    _insert(conf, "mode", mode)
    if connect:
        _insert(conf, "connect/endpoints", connect)
    _insert(conf, "listen/endpoints", list(opts.listen))
    _insert(conf, "scouting/multicast/enabled", False)
    _insert(conf, "scouting/gossip/enabled", False)
    if mode != "router":   # start without the router; keep trying to reach it
        _insert(conf, "connect/timeout_ms", -1)
        _insert(conf, "connect/retry", {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2})
        _insert(conf, "connect/exit_on_failure", False)
    if opts.lease_ms:
        _insert(conf, "transport/link/tx/lease", int(opts.lease_ms))
        _insert(conf, "transport/link/tx/keep_alive", 4)
    if opts.user:
        _insert(conf, "transport/auth/usrpwd/user", opts.user)
        _insert(conf, "transport/auth/usrpwd/password", opts.password)
    _insert_tls(conf, opts, mode)
    return conf


def _insert_tls(conf: zenoh.Config, opts: ZenohOptions, mode: str) -> None:
    """The router presents its certificate and asks for the clients'; a client checks
    the router's against the CA and presents its own."""
    if not (opts.tls_ca_file or opts.tls_cert_file):
        return
    for path in (opts.tls_ca_file, opts.tls_cert_file, opts.tls_key_file):
        if not path or not Path(path).is_file():
            raise ConfigError(f"TLS needs the CA, certificate and key files; {path or 'one is not set'}: "
                              "no such file")
    side = "listen" if mode == "router" else "connect"
    _insert(conf, "transport/link/tls/root_ca_certificate", str(opts.tls_ca_file))
    _insert(conf, f"transport/link/tls/{side}_certificate", str(opts.tls_cert_file))
    _insert(conf, f"transport/link/tls/{side}_private_key", str(opts.tls_key_file))
    _insert(conf, "transport/link/tls/enable_mtls", True)


def _insert(conf: zenoh.Config, key: str, value: Any) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except Exception as exc:
        raise ConfigError(f"zenoh option {key}={value!r}: {exc}") from None


def _is_loopback(endpoint: str) -> bool:
    if endpoint.startswith("unixsock-stream/"):
        return True
    host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


class Subscription(Generic[M]):
    """A typed subscription; see :meth:`Bus.subscribe`."""

    def __init__(self, bus: "Bus", key: str, cls: type[M], handler: Callable[[M], None],
                 inline: bool = False) -> None:
        self.key, self.cls, self.handler = key, cls, handler
        self.received = 0
        self.dropped = 0
        self.shared = 0                   # of the samples, those that came through zenoh's shared memory
        self._bus = bus
        self._sub = bus.session.declare_subscriber(key, self._on_inline if inline else self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._bus._enqueue(self, self._bytes(sample))

    def _on_inline(self, sample: zenoh.Sample) -> None:
        try:
            self.deliver(self._bytes(sample))
        except Exception:
            log.exception("an inline handler on %s failed", self.key)

    def _bytes(self, sample: zenoh.Sample) -> bytes:
        payload = sample.payload
        if payload.as_shm() is not None:
            self.shared += 1
        return payload.to_bytes()

    def deliver(self, payload: bytes) -> None:
        try:
            msg = codec.decode(self.cls, payload)
        except ProtocolError as exc:
            self.dropped += 1
            self._bus.drops[self.key] += 1
            log.warning("dropped a bad %s message on %s: %s", self.cls.TYPE, self.key, exc)
            return
        self.received += 1
        self.handler(msg)

    def undeclare(self) -> None:
        self._sub.undeclare()


class Publisher(Generic[M]):
    def __init__(self, session: zenoh.Session, key: str, cls: type[M]) -> None:
        self.key, self.cls = key, cls
        self._pub = session.declare_publisher(key)

    @property
    def has_subscribers(self) -> bool:
        status = self._pub.matching_status
        return bool(getattr(status, "matching", status))

    def put(self, msg: M) -> None:
        if type(msg) is not self.cls:
            raise TypeError(f"{self.key} carries {self.cls.__name__}, not {type(msg).__name__}")
        self._pub.put(codec.encode(msg))


class Bus:
    """One zenoh session, its typed endpoints and the thread that runs handlers."""

    def __init__(self, conf: zenoh.Config, queue_size: int = 1024) -> None:
        self.session = zenoh.open(conf)
        self.drops: Counter[str] = Counter()
        self.overflow = 0
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()     # C-level: wakes the thread fast
        self._queue_size = queue_size
        self._owned: list[Any] = []
        self._closed = False
        self.subscriptions: list[Subscription] = []
        self._thread = threading.Thread(target=self._run, name="bus", daemon=True)
        self._thread.start()

    def publisher(self, key: str, cls: type[M]) -> Publisher[M]:
        pub = Publisher(self.session, key, cls)
        self._owned.append(pub._pub)
        return pub

    def subscribe(self, key: str, cls: type[M], handler: Callable[[M], None],
                  inline: bool = False) -> Subscription[M]:
        """Call ``handler(msg)`` on the bus thread for every valid message on ``key``.

        ``inline``: decode and call it in zenoh's callback instead, saving a thread
        hop; only for handlers that take microseconds (storing the latest value)."""
        sub = Subscription(self, key, cls, handler, inline)
        self._owned.append(sub._sub)
        self.subscriptions.append(sub)
        return sub

    def declare_token(self, key: str) -> Any:
        token = self.session.liveliness().declare_token(key)
        self._owned.append(token)
        return token

    def watch_liveliness(self, key: str, handler: Callable[[str, bool], None]) -> Callable[[], None]:
        """Call ``handler(key, alive)`` as tokens matching ``key`` appear and go; the
        function that stops watching."""
        def on_sample(sample: zenoh.Sample) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            self._enqueue_call(lambda: handler(str(sample.key_expr), alive))
        sub = self.session.liveliness().declare_subscriber(key, on_sample, history=True)
        self._owned.append(sub)

        def stop() -> None:
            if sub in self._owned:
                self._owned.remove(sub)
                sub.undeclare()
        return stop

    def queryable(self, key: str, handler: Callable[[bytes], bytes | list[bytes]], inline: bool = False) -> None:
        """Answer every query on ``key`` with ``handler(payload)`` run on the bus thread,
        or on zenoh's thread if ``inline`` (a list: one reply per item)."""
        def on_query(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            def answer() -> None:
                try:
                    replies = handler(payload)
                    for reply in (replies if isinstance(replies, list) else [replies]):
                        query.reply(query.key_expr, reply)
                finally:
                    query.drop()
            if inline:
                answer()
            else:
                self._enqueue_call(answer)
        q = self.session.declare_queryable(key, on_query)
        self._owned.append(q)

    def request(self, key: str, payload: bytes, timeout_s: float) -> list[bytes]:
        """Send a query and collect the payloads of every OK reply within ``timeout_s``
        (all of them: several replies on one key are not consolidated)."""
        replies = self.session.get(key, payload=payload, timeout=timeout_s,
                                   consolidation=zenoh.ConsolidationMode.NONE)
        out = []
        for reply in replies:
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
        return out

    def _enqueue(self, sub: Subscription, payload: bytes) -> None:
        if self._inbox.qsize() >= self._queue_size:
            self.overflow += 1
            sub.dropped += 1
            return
        self._inbox.put((sub.deliver, payload))

    def call_soon(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the bus thread, after the handlers already queued."""
        self._enqueue_call(fn)

    def _enqueue_call(self, fn: Callable[[], None]) -> None:
        if self._inbox.qsize() >= self._queue_size:
            self.overflow += 1
            return
        self._inbox.put((fn, None))

    def _run(self) -> None:
        while True:
            fn, payload = self._inbox.get()
            if fn is None:
                return
            try:
                fn() if payload is None else fn(payload)
            except Exception:
                log.exception("a bus handler failed; the bus goes on")

    @property
    def dropped_total(self) -> int:
        return sum(self.drops.values()) + self.overflow

    def close(self) -> None:
        """Ends the bus thread and the zenoh session (once: closing again does nothing)."""
        if self._closed:
            return
        self._closed = True
        self._inbox.put((None, None))
        self._thread.join(timeout=1.0)
        for entity in reversed(self._owned):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._owned.clear()
        self.session.close()

    def __enter__(self) -> "Bus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
