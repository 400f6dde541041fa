"""``mc-gs serve``: the live view, one page over HTTP (aiohttp) with the fleet pushed
to it over a WebSocket at the settings' rate, and the operator's actions.

Routes: ``/`` the page and ``/static/*`` its script and style (all in the package: it
works offline); ``/api/map`` the latest mission's map; ``/api/live`` the WebSocket of
frames (:meth:`FleetView.snapshot`); ``POST /api/command``, ``/api/swap`` and
``/api/plan`` the actions, answered with ``{"ok", "message"}``. Every request needs a
known token unless the server is the local operator's (:mod:`.live_access`).
"""
from __future__ import annotations

import asyncio
import json
import logging
import ssl
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from aiohttp import WSMsgType, web

from protocol.errors import LinkError, MulticoverError, PlanError
from protocol.plan import parse_plan_text

from ..reports.map_export import live_map
from .commands import GroundStation, new_mission_id, plan_agents
from .fleet_view import FleetView
from .live_access import COOKIE, Access, Token

log = logging.getLogger(__name__)
PAGE = Path(__file__).resolve().parent / "live_page"
STATIC = {"app.js": "text/javascript", "style.css": "text/css"}
MAX_PLAN_BYTES = 20 * 1024 * 1024
COMMANDS = ("start", "pause", "resume", "abort")
PUSHER = web.AppKey("pusher", asyncio.Task)
WHO = web.RequestKey("who", Token)


class ActionRefused(MulticoverError, ValueError):
    """An operator's action that the fleet or the ground station refused; ``status``: its HTTP code."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class Operator:
    """The operator's actions on the latest mission, as the mc-gs commands do them."""
    gs: GroundStation
    view: FleetView
    timeout_s: float = 5.0

    def _mission(self):
        rec = self.view.record
        m = rec.latest_mission()
        plan = rec.plan(m.id) if m else None
        if plan is None:
            raise ActionRefused("no mission in the record: upload a plan first", 409)
        return m, plan

    @staticmethod
    def _uavs(plan, team: int | None) -> tuple[list[int], str]:
        if team is None:
            return plan_agents(plan), "all teams" if len(plan.teams) > 1 else "the team"
        for t in plan.teams:
            if t.id == team:
                return list(t.uavs), f"team {team}"
        raise ActionRefused(f"team {team}: the plan's teams are {', '.join(str(t.id) for t in plan.teams)}")

    def _record(self, mission_id: str, who: Token, text: str) -> None:
        self.view.record.add_action(mission_id, self.view.latest_t_s(), who.name, text)
        self.view.note("operator", f"{text} (by {who.name})")

    def command(self, command: str, team: int | None, who: Token) -> str:
        if command not in COMMANDS:
            raise ActionRefused(f"command {command!r}: one of {', '.join(COMMANDS)}")
        m, plan = self._mission()
        uavs, whom = self._uavs(plan, team)
        try:
            self.gs.command(command, m.id, uavs, timeout_s=self.timeout_s)
        except LinkError as exc:
            self._record(m.id, who, f"{command} {whom}: failed: {exc}")
            raise ActionRefused(str(exc), 502) from None
        if command == "abort" and team is None:
            self.view.record.set_state(m.id, "aborted")
            self.view.mission_changed()
        self._record(m.id, who, f"{command} {whom}")
        return f"{command}: accepted by UAVs {', '.join(map(str, uavs))}"

    def swap(self, team: int | None, who: Token) -> str:
        m, plan = self._mission()
        uavs, whom = self._uavs(plan, team)
        try:
            self.gs.swap_batteries(uavs, timeout_s=self.timeout_s)
        except LinkError as exc:
            raise ActionRefused(str(exc), 502) from None
        self._record(m.id, who, f"battery swap {whom}")
        return f"batteries swapped on UAVs {', '.join(map(str, uavs))}: start begins the next sortie"

    def upload(self, text: str, mission_id: str | None, who: Token) -> str:
        try:
            plan = parse_plan_text(text, "uploaded plan")
        except PlanError as exc:
            raise ActionRefused(str(exc)) from None
        mission_id = mission_id or new_mission_id(plan)
        rec = self.view.record
        held = rec.held(mission_id)
        try:
            acks = self.gs.upload(plan, mission_id, timeout_s=self.timeout_s, captured=held)
        except LinkError as exc:
            raise ActionRefused(str(exc), 502) from None
        rec.new_mission(mission_id, plan.scene, len(plan.constellations), plan.to_json())
        self.view.mission_changed()
        self._record(mission_id, who, f"upload of {plan.scene} ({len(plan.constellations)} constellations)")
        answers = "; ".join(f"UAV {u} accepted as {a.role}" for u, a in sorted(acks.items()))
        return f"mission {mission_id} uploaded: {answers}"


def _secret(request: web.Request) -> str | None:
    header = request.headers.get("Authorization", "")
    if header.startswith("Bearer "):
        return header[7:].strip()
    return request.query.get("token") or request.cookies.get(COOKIE)


class LiveView:
    """The aiohttp application around a :class:`FleetView` and an :class:`Operator`."""

    def __init__(self, view: FleetView, operator: Operator | None, access: Access, push_hz: float = 10.0,
                 tiles: str | None = None, secure: bool = False) -> None:
        self.view, self.operator, self.access = view, operator, access
        self.push_s = 1.0 / push_hz
        self.tiles, self.secure = tiles, secure
        self.sockets: set[web.WebSocketResponse] = set()
        self.actions = ThreadPoolExecutor(max_workers=2, thread_name_prefix="live-action")
        self.frames_sent = 0

    def app(self) -> web.Application:
        app = web.Application(middlewares=[self._auth], client_max_size=MAX_PLAN_BYTES)
        app.router.add_get("/", self._page)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/api/map", self._map)
        app.router.add_get("/api/live", self._live)
        app.router.add_post("/api/command", self._act(self._command))
        app.router.add_post("/api/swap", self._act(self._swap))
        app.router.add_post("/api/plan", self._act(self._plan))
        app.on_startup.append(self._start_pushing)
        app.on_shutdown.append(self._close_sockets)
        return app

    @web.middleware
    async def _auth(self, request: web.Request, handler):
        who = self.access.who(_secret(request))
        if who is None:
            return web.json_response({"ok": False, "message": "a valid token is needed (open the page with "
                                                              "?token=...; mc-gs secure-fleet writes them)"},
                                     status=401)
        request[WHO] = who
        response = await handler(request)
        if "token" in request.query and not self.access.open:
            response.set_cookie(COOKIE, request.query["token"], httponly=True, samesite="Strict", secure=self.secure)
        return response

    async def _page(self, request: web.Request) -> web.StreamResponse:
        if "token" in request.query and not self.access.open:          # keep the secret out of the address bar
            response = web.HTTPFound("/")
            response.set_cookie(COOKIE, request.query["token"], httponly=True, samesite="Strict", secure=self.secure)
            raise response
        return web.FileResponse(PAGE / "index.html", headers={"Cache-Control": "no-cache"})

    async def _static(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        if name not in STATIC:
            raise web.HTTPNotFound()
        return web.FileResponse(PAGE / name, headers={"Content-Type": STATIC[name], "Cache-Control": "no-cache"})

    async def _map(self, request: web.Request) -> web.Response:
        rec = self.view.record
        m = rec.latest_mission()
        plan = rec.plan(m.id) if m else None
        doc = live_map(plan) if plan is not None else {"crs": "local", "features": [], "teams": []}
        doc.update(mission=m.id if m else None, tiles=self.tiles, who=request[WHO].name,
                   may_act=request[WHO].may_act)
        return web.json_response(doc)

    async def _live(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=5.0)
        await ws.prepare(request)
        await ws.send_str(json.dumps(self.view.snapshot()))
        self.sockets.add(ws)
        try:
            async for msg in ws:
                if msg.type == WSMsgType.ERROR:
                    break
        finally:
            self.sockets.discard(ws)
        return ws

    async def _start_pushing(self, app: web.Application) -> None:
        app[PUSHER] = asyncio.get_running_loop().create_task(self._push())

    async def _push(self) -> None:
        """One frame a tick, the same for every page: the events new since the last tick."""
        seq = 0
        loop = asyncio.get_running_loop()
        while True:
            tick = loop.time()
            if not self.sockets:                   # no page: nothing to build (a new one gets a whole frame)
                await asyncio.sleep(self.push_s)
                continue
            frame = self.view.snapshot(after_event=seq)
            seq = max([seq] + [e["seq"] for e in frame["events"]])
            text = json.dumps(frame)
            for ws in list(self.sockets):
                try:
                    await asyncio.wait_for(ws.send_str(text), self.push_s * 5)
                    self.frames_sent += 1
                except (ConnectionError, asyncio.TimeoutError, RuntimeError):
                    self.sockets.discard(ws)
                    await ws.close()
            await asyncio.sleep(max(0.0, self.push_s - (loop.time() - tick)))

    async def _close_sockets(self, app: web.Application) -> None:
        app[PUSHER].cancel()
        for ws in list(self.sockets):
            await ws.close(code=1001, message=b"server going down")

    def _act(self, action):
        async def handler(request: web.Request) -> web.Response:
            who: Token = request[WHO]
            if not who.may_act:
                return web.json_response({"ok": False, "message": f"token {who.name!r} may only watch: "
                                                                  "actions are refused"}, status=403)
            if self.operator is None:
                return web.json_response({"ok": False, "message": "this view only watches"}, status=403)
            try:
                body = await action(request)
                message = await asyncio.get_running_loop().run_in_executor(self.actions, body, who)
            except ActionRefused as exc:
                return web.json_response({"ok": False, "message": str(exc)}, status=exc.status)
            return web.json_response({"ok": True, "message": message})
        return handler

    @staticmethod
    async def _json(request: web.Request) -> dict:
        try:
            doc = await request.json()
        except ValueError:
            raise ActionRefused("the request's body is not JSON") from None
        if not isinstance(doc, dict):
            raise ActionRefused("the request's body must be a JSON object")
        team = doc.get("team")
        if team is not None and (not isinstance(team, int) or isinstance(team, bool)):
            raise ActionRefused(f"team {team!r}: a team id (a number) or null for every team")
        return doc

    async def _command(self, request: web.Request):
        doc = await self._json(request)
        return lambda who: self.operator.command(str(doc.get("command")), doc.get("team"), who)

    async def _swap(self, request: web.Request):
        doc = await self._json(request)
        return lambda who: self.operator.swap(doc.get("team"), who)

    async def _plan(self, request: web.Request):
        try:
            text = await request.text()
        except UnicodeDecodeError:
            raise ActionRefused("the plan file is not UTF-8 text") from None
        mission_id = request.query.get("mission") or None
        return lambda who: self.operator.upload(text, mission_id, who)


class LiveViewServer:
    """The live view's HTTP server on its own thread and event loop."""

    def __init__(self, live: LiveView, host: str, port: int, ssl_context: ssl.SSLContext | None = None) -> None:
        self.live, self.host, self.port, self.ssl = live, host, port, ssl_context
        self._loop = asyncio.new_event_loop()
        self._runner: web.AppRunner | None = None
        self._thread = threading.Thread(target=self._loop.run_forever, name="live-view", daemon=True)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'https' if self.ssl else 'http'}://{host}:{self.port}/"

    def start(self) -> str:
        """Listen (LinkError naming the address when it cannot) and serve; the page's address."""
        self._thread.start()
        future = asyncio.run_coroutine_threadsafe(self._start(), self._loop)
        try:
            future.result(timeout=10.0)
        except OSError as exc:
            raise LinkError(f"live view: cannot listen on {self.host}:{self.port}: {exc.strerror or exc}") from None
        return self.url

    async def _start(self) -> None:
        self._runner = web.AppRunner(self.live.app(), access_log=None, shutdown_timeout=1.0)
        await self._runner.setup()
        await web.TCPSite(self._runner, self.host, self.port, ssl_context=self.ssl).start()

    def stop(self) -> None:
        if self._runner is not None:
            asyncio.run_coroutine_threadsafe(self._runner.cleanup(), self._loop).result(timeout=5.0)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        self.live.actions.shutdown(wait=False, cancel_futures=True)


def tls_context(cert_file: str, key_file: str) -> ssl.SSLContext | None:
    from protocol.errors import ConfigError
    if not (cert_file or key_file):
        return None
    if not (cert_file and key_file):
        raise ConfigError("HTTPS needs both --tls-cert and --tls-key")
    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    try:
        ctx.load_cert_chain(cert_file, key_file)
    except (OSError, ssl.SSLError) as exc:
        raise ConfigError(f"--tls-cert {cert_file} / --tls-key {key_file}: {exc}") from None
    return ctx


def watch_fleet(gs: GroundStation, view: FleetView) -> None:
    """Feed ``view`` from the bus: every UAV's state and status, the mission's events."""
    from protocol.messages import UavState
    gs.bus.subscribe(gs.keys.state("*"), UavState, view.on_state)
    gs.follow(view.on_event, view.on_status)


@dataclass(frozen=True)
class Listening:
    """Where and how the live view listens, checked against the access rules."""
    host: str
    port: int
    access: Access
    ssl_context: ssl.SSLContext | None = None


def listening(http: str, settings, tokens_file: str = "", cert_file: str = "", key_file: str = "") -> Listening:
    """``--http`` with the tokens and TLS files (by default the settings' ``live_view``);
    ConfigError when an address beyond loopback lacks TLS or tokens."""
    from .live_access import check_listen, load_tokens, parse_http
    host, port = parse_http(http)
    lv = settings.live_view
    tokens_file, cert_file, key_file = (tokens_file or lv.tokens_file, cert_file or lv.tls_cert_file,
                                        key_file or lv.tls_key_file)
    access = load_tokens(tokens_file) if tokens_file else Access()
    context = tls_context(cert_file, key_file)
    check_listen(host, context is not None, access)
    return Listening(host, port, access, context)


def start_live_view(gs: GroundStation, view: FleetView, where: Listening, push_hz: float = 10.0,
                    tiles: str | None = None) -> LiveViewServer:
    """Serve the live view and feed it from the bus; the server (``url``: the page's address)."""
    live = LiveView(view, Operator(gs, view), where.access, push_hz=push_hz, tiles=tiles,
                    secure=where.ssl_context is not None)
    server = LiveViewServer(live, where.host, where.port, where.ssl_context)
    server.start()
    watch_fleet(gs, view)
    return server
