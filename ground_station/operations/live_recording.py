"""``mc-gs record --out FILE``: a live mission into an MCAP file that Foxglove opens,
from what the bus carries, in the same channels as a run's ``mission.mcap``:
``/scene`` (the recorded plan, again when another is uploaded), ``/uav/<id>/believed``
(PoseInFrame with its heading) and ``/uav/<id>/gnss`` (LocationFix) at 10 Hz,
``/uav/<id>/battery`` at 1 Hz, ``/events``. The simulator's truth and the capture
images are not on the bus: a run folder's ``mission.mcap`` has them.
"""
from __future__ import annotations

import math
import threading
from pathlib import Path

from protocol.geodesy import PX4_SITL_HOME, to_geodetic
from protocol.messages import MissionEvent, UavState

from ..reports.mission_recording import (BATTERY_HZ, FRAME, battery_vector, enu_attitude, enu_vector,
                                         nanoseconds, scene_update, timestamp)
from .record import MissionRecord

POSE_HZ = 10.0


class LiveRecording:
    """An open MCAP file fed from the bus (any thread); :meth:`close` finishes it."""

    def __init__(self, path: str | Path, record: MissionRecord) -> None:
        import foxglove
        from foxglove import channels, messages
        self.path, self.record = Path(path), record
        self._m, self._ch = messages, channels
        self._context = foxglove.Context()
        self._writer = foxglove.open_mcap(str(self.path), allow_overwrite=True, context=self._context)
        self._lock = threading.Lock()
        self._channels: dict[str, object] = {}
        self._last: dict[tuple[int, str], float] = {}
        self._mission: str | None = None
        self._origin = PX4_SITL_HOME
        self._closed = False
        self.messages = 0

    def _channel(self, topic: str, kind: str):
        if topic not in self._channels:
            self._channels[topic] = getattr(self._ch, kind)(topic, context=self._context)
        return self._channels[topic]

    def _due(self, uav: int, what: str, t_s: float, hz: float) -> bool:
        if t_s - self._last.get((uav, what), -math.inf) < 1.0 / hz - 1e-6:
            return False
        self._last[uav, what] = t_s
        return True

    def _scene(self, t_s: float) -> None:
        """The latest mission's plan, when it is new."""
        m = self.record.latest_mission()
        if m is None or m.id == self._mission:
            return
        plan = self.record.plan(m.id)
        self._mission = m.id
        if plan is not None:
            self._origin = plan.origin or PX4_SITL_HOME
            self._channel("/scene", "SceneUpdateChannel").log(scene_update(self._m, plan, t_s),
                                                             log_time=nanoseconds(t_s))
            self.messages += 1

    def on_state(self, s: UavState) -> None:
        m, t, u = self._m, s.t_s, s.uav_id
        with self._lock:
            if self._closed:
                return
            self._scene(t)
            if self._due(u, "pose", t, POSE_HZ):
                ned = (s.north_m, s.east_m, s.down_m)
                pose = m.Pose(position=enu_vector(m, ned), orientation=enu_attitude(m, math.radians(s.yaw_deg)))
                self._channel(f"/uav/{u}/believed", "PoseInFrameChannel").log(
                    m.PoseInFrame(timestamp=timestamp(m, t), frame_id=FRAME, pose=pose), log_time=nanoseconds(t))
                lat, lon, alt = to_geodetic(self._origin, s.north_m, s.east_m, s.down_m)
                self._channel(f"/uav/{u}/gnss", "LocationFixChannel").log(
                    m.LocationFix(timestamp=timestamp(m, t), frame_id=f"uav{u}", latitude=float(lat),
                                  longitude=float(lon), altitude=float(alt)), log_time=nanoseconds(t))
                self.messages += 2
            if s.battery_pct >= 0 and self._due(u, "battery", t, BATTERY_HZ):
                self._channel(f"/uav/{u}/battery", "Vector3Channel").log(battery_vector(m, s.battery_pct),
                                                                         log_time=nanoseconds(t))
                self.messages += 1

    def on_event(self, e: MissionEvent) -> None:
        m = self._m
        level = m.LogLevel.Warning if e.kind.value in ("warning", "aborted", "battery_low") else m.LogLevel.Info
        text = f"{e.kind.value}: {e.detail}" + (f" (constellation {e.constellation})" if e.constellation >= 0 else "")
        with self._lock:
            if self._closed:
                return
            self._channel("/events", "LogChannel").log(
                m.Log(timestamp=timestamp(m, e.t_s), level=level, message=text, name=f"uav{e.uav_id}"),
                log_time=nanoseconds(e.t_s))
            self.messages += 1

    def close(self) -> None:
        """Finish the file; what the bus hands over afterwards is dropped."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.close()
