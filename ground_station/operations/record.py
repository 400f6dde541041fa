"""The mission record: SQLite in WAL mode, one transaction per change, so a killed
ground station never leaves a half-written record and a restarted one finds the
mission where it was."""
from __future__ import annotations

import sqlite3
from contextlib import contextmanager
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from protocol.errors import PlanError
from protocol.messages import AgentStatus, MissionEvent
from protocol.plan import Plan, parse_plan_text

SCHEMA = """
CREATE TABLE IF NOT EXISTS missions (
  id TEXT PRIMARY KEY, scene TEXT NOT NULL, created_wall REAL NOT NULL, state TEXT NOT NULL,
  steps_total INTEGER NOT NULL, plan_json TEXT NOT NULL, updated_wall REAL NOT NULL);
CREATE TABLE IF NOT EXISTS events (
  id INTEGER PRIMARY KEY AUTOINCREMENT, mission_id TEXT NOT NULL, t_s REAL, uav INTEGER, kind TEXT NOT NULL,
  step INTEGER, constellation INTEGER, detail TEXT, wall REAL NOT NULL);
CREATE TABLE IF NOT EXISTS captures (
  mission_id TEXT NOT NULL, constellation INTEGER NOT NULL, uav INTEGER NOT NULL, t_s REAL NOT NULL,
  step INTEGER, PRIMARY KEY (mission_id, constellation, uav));
CREATE TABLE IF NOT EXISTS agent_status (
  id INTEGER PRIMARY KEY AUTOINCREMENT, mission_id TEXT, uav INTEGER NOT NULL, t_s REAL, phase TEXT, mode TEXT,
  step INTEGER, steps_total INTEGER, north_m REAL, east_m REAL, down_m REAL, speed_m_s REAL,
  formation_error_m REAL, link_ok INTEGER, peer_ok INTEGER, localization TEXT, wall REAL NOT NULL,
  battery_pct REAL);
CREATE INDEX IF NOT EXISTS events_mission ON events (mission_id, id);
CREATE UNIQUE INDEX IF NOT EXISTS events_once ON events (mission_id, uav, kind, t_s, step, constellation);
CREATE INDEX IF NOT EXISTS status_uav ON agent_status (uav, id);
"""
STATE_OF_EVENT = {"started": "flying", "paused": "paused", "resumed": "flying", "aborted": "aborted",
                  "mission_complete": "complete", "sortie_complete": "landed"}


@dataclass(frozen=True)
class MissionSummary:
    id: str
    scene: str
    state: str
    steps_total: int
    captured: int
    created_wall: float


@dataclass(frozen=True)
class TeamProgress:
    team: int
    uavs: tuple[int, ...]
    captured: int
    constellations: int


class MissionRecord:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=5.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA)
        columns = {r[1] for r in self._db.execute("PRAGMA table_info(agent_status)")}
        if "battery_pct" not in columns:                      # a record written before batteries
            self._db.execute("ALTER TABLE agent_status ADD COLUMN battery_pct REAL")
        self._plans: dict[str, Plan | None] = {}      # parsed once per mission

    @contextmanager
    def _tx(self):
        """One transaction: committed whole, or rolled back whole."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def new_mission(self, mission_id: str, scene: str, steps_total: int, plan_json: str) -> None:
        now = time.time()
        self._plans.pop(mission_id, None)
        with self._tx() as db:
            db.execute("INSERT OR REPLACE INTO missions VALUES (?, ?, ?, 'uploaded', ?, ?, ?)",
                       (mission_id, scene, now, steps_total, plan_json, now))

    def add_event(self, e: MissionEvent) -> None:
        with self._tx() as db:
            new = db.execute("INSERT OR IGNORE INTO events (mission_id, t_s, uav, kind, step, constellation, detail, "
                             "wall) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                             (e.mission_id, e.t_s, e.uav_id, e.kind, e.step, e.constellation, e.detail,
                              time.time())).rowcount
            if not new:
                return                                   # already recorded (live and from an agent's history)
            if e.kind == "capture":
                db.execute("INSERT OR IGNORE INTO captures VALUES (?, ?, ?, ?, ?)",
                           (e.mission_id, e.constellation, e.uav_id, e.t_s, e.step))
            state = STATE_OF_EVENT.get(e.kind)
            if e.kind == "mission_complete" and not self._every_team_done(db, e.mission_id):
                state = None
            if e.kind == "sortie_complete" and self._state(db, e.mission_id) == "complete":
                state = None
            if state and (e.kind != "started" or self._state(db, e.mission_id) in ("uploaded", "paused", "landed")):
                db.execute("UPDATE missions SET state = ?, updated_wall = ? WHERE id = ?",
                           (state, time.time(), e.mission_id))

    def add_action(self, mission_id: str, t_s: float | None, who: str, detail: str) -> None:
        """An operator's action (the live view's): an ``operator`` event naming the token."""
        with self._tx() as db:
            db.execute("INSERT INTO events (mission_id, t_s, uav, kind, step, constellation, detail, wall) "
                       "VALUES (?, ?, NULL, 'operator', NULL, NULL, ?, ?)",
                       (mission_id, t_s, f"{detail} (by {who})", time.time()))

    def set_state(self, mission_id: str, state: str) -> None:
        with self._tx() as db:
            db.execute("UPDATE missions SET state = ?, updated_wall = ? WHERE id = ?", (state, time.time(), mission_id))

    def _every_team_done(self, db, mission_id: str) -> bool:
        """Each team's leader has said its part of the mission is complete."""
        plan = self.plan(mission_id)
        if plan is None:
            return True
        done = {r[0] for r in db.execute("SELECT DISTINCT uav FROM events WHERE mission_id = ? AND "
                                         "kind = 'mission_complete'", (mission_id,))}
        return {t.uavs[0] for t in plan.teams} <= done

    def plan(self, mission_id: str) -> Plan | None:
        """The mission's recorded plan (None: no such mission, or not a plan this version reads)."""
        if mission_id not in self._plans:
            row = self._db.execute("SELECT plan_json FROM missions WHERE id = ?", (mission_id,)).fetchone()
            try:
                self._plans[mission_id] = parse_plan_text(row[0], "recorded plan") if row else None
            except PlanError:
                self._plans[mission_id] = None
        return self._plans[mission_id]

    def held(self, mission_id: str) -> frozenset[int]:
        """The constellations this mission has captured by every UAV of the team that flies
        each: a restarted mission goes on after them, never capturing one twice."""
        plan = self.plan(mission_id)
        rows = self._db.execute("SELECT constellation, uav FROM captures WHERE mission_id = ?", (mission_id,))
        by: dict[int, set[int]] = {}
        for cid, uav in rows:
            by.setdefault(cid, set()).add(uav)
        if plan is None:
            return frozenset(by)
        return frozenset(c for c, uavs in by.items()
                         if c in plan.by_id and set(plan.teams[plan.team_index_of(c)].uavs) <= uavs)

    def team_progress(self, mission_id: str) -> list[TeamProgress]:
        """Each team's captured constellations of its own, in the plan's teams."""
        plan = self.plan(mission_id)
        if plan is None:
            return []
        done = {r[0] for r in self._db.execute("SELECT DISTINCT constellation FROM captures WHERE mission_id = ?",
                                               (mission_id,))}
        return [TeamProgress(t.id, t.uavs, sum(1 for c in t.order if c in done), len(t.order)) for t in plan.teams]

    @staticmethod
    def _state(db, mission_id: str) -> str | None:
        row = db.execute("SELECT state FROM missions WHERE id = ?", (mission_id,)).fetchone()
        return row[0] if row else None

    def add_status(self, s: AgentStatus) -> None:
        with self._tx() as db:
            db.execute("INSERT INTO agent_status (mission_id, uav, t_s, phase, mode, step, steps_total, north_m, "
                       "east_m, down_m, speed_m_s, formation_error_m, link_ok, peer_ok, localization, wall, "
                       "battery_pct) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (s.mission_id, s.uav_id, s.t_s, s.phase, s.autopilot_mode, s.step, s.steps_total, s.north_m,
                        s.east_m, s.down_m, s.speed_m_s, s.formation_error_m, int(s.link_ok), int(s.peer_ok),
                        s.localization, time.time(), s.battery_pct))

    # ------------------------------------------------------------ reading
    def latest_mission(self) -> MissionSummary | None:
        row = self._db.execute("SELECT id FROM missions ORDER BY created_wall DESC LIMIT 1").fetchone()
        return self.mission(row[0]) if row else None

    def mission(self, mission_id: str) -> MissionSummary | None:
        row = self._db.execute("SELECT id, scene, state, steps_total, created_wall FROM missions WHERE id = ?",
                               (mission_id,)).fetchone()
        if row is None:
            return None
        captured = self._db.execute("SELECT COUNT(DISTINCT constellation) FROM captures WHERE mission_id = ?",
                                    (mission_id,)).fetchone()[0]
        return MissionSummary(row[0], row[1], row[2], row[3], captured, row[4])

    def plan_json(self, mission_id: str) -> str:
        return self._db.execute("SELECT plan_json FROM missions WHERE id = ?", (mission_id,)).fetchone()[0]

    def events(self, mission_id: str) -> list[tuple]:
        return self._db.execute("SELECT t_s, uav, kind, step, constellation, detail FROM events "
                                "WHERE mission_id = ? ORDER BY id", (mission_id,)).fetchall()

    def captures(self, mission_id: str) -> list[tuple]:
        return self._db.execute("SELECT constellation, uav, t_s FROM captures WHERE mission_id = ? "
                                "ORDER BY t_s, uav", (mission_id,)).fetchall()

    def last_status(self, uav: int) -> dict | None:
        cur = self._db.execute("SELECT * FROM agent_status WHERE uav = ? ORDER BY id DESC LIMIT 1", (uav,))
        row = cur.fetchone()
        return dict(zip([c[0] for c in cur.description], row)) if row else None

    def integrity(self) -> str:
        return self._db.execute("PRAGMA integrity_check").fetchone()[0]

    def close(self) -> None:
        self._db.close()


def record_in(folder: str | Path) -> Path:
    """The record of a data folder (``missions.sqlite``) or of a run folder that mc-demo
    wrote (``record.sqlite``): whichever is there, the data folder's first."""
    folder = Path(folder)
    data, run = folder / "missions.sqlite", folder / "record.sqlite"
    return run if run.exists() and not data.exists() else data


def default_data_dir() -> Path:
    import os
    return Path(os.environ.get("MC_DATA", Path.home() / ".local" / "share" / "multicover"))
