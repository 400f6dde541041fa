"""The MAVLink mission protocol as PX4 answers it, for one autopilot.

A ground station uploads a mission (MISSION_COUNT, then the autopilot requests each
MISSION_ITEM_INT in turn and closes with MISSION_ACK), downloads it
(MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT -> MISSION_ITEM_INT) and
clears it (MISSION_CLEAR_ALL -> MISSION_ACK). Geofence and rally lists are empty and
not taken. The mission is stored, not flown: multicover's vehicles fly offboard from
their agents (docs/mavlink.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mav

MAX_ITEMS = 500
REQUEST_TIMEOUT_S = 0.5        # re-request an item not received within this (simulation time)
REQUEST_RETRIES = 5
COMMANDS = {mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_DO_CHANGE_SPEED,
            mav.MAV_CMD_CONDITION_YAW, mav.MAV_CMD_DO_SET_CAM_TRIGG_DIST, mav.MAV_CMD_IMAGE_START_CAPTURE,
            mav.MAV_CMD_DO_MOUNT_CONTROL, mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW}
FRAMES = {mav.MAV_FRAME_MISSION, mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_INT,
          mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True)
class Item:
    seq: int
    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int                      # latitude * 1e7 (or a local x)
    y: int
    z: float


@dataclass
class Upload:
    """An upload in progress from one ground station on one link."""
    partner: tuple[int, int]
    count: int
    items: list[Item] = field(default_factory=list)
    asked_t_s: float = 0.0
    tries: int = 0


class MissionStore:
    def __init__(self) -> None:
        self.items: list[Item] = []
        self.uploads: dict[str, Upload] = {}       # link name -> the upload on it

    def handle(self, msg, link, t_s: float) -> list:
        """The replies to one mission message (none for what is not one)."""
        kind, src = msg.get_type(), (msg.get_srcSystem(), msg.get_srcComponent())
        m = link.mav
        mission_type = getattr(msg, "mission_type", mav.MAV_MISSION_TYPE_MISSION)
        if kind == "MISSION_REQUEST_LIST":
            count = len(self.items) if mission_type == mav.MAV_MISSION_TYPE_MISSION else 0
            return [m.mission_count_encode(*src, count, mission_type)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return [self._item_message(m, src, msg.seq, kind == "MISSION_REQUEST_INT", mission_type)]
        if kind == "MISSION_CLEAR_ALL":
            if mission_type in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_ALL):
                self.items = []
            return [m.mission_ack_encode(*src, mav.MAV_MISSION_ACCEPTED, mission_type)]
        if kind == "MISSION_COUNT":
            return self._start_upload(m, link.name, src, msg.count, mission_type, t_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._take_item(m, link.name, src, msg, t_s)
        if kind == "MISSION_ACK":
            return []
        return []

    def _item_message(self, m, src, seq: int, as_int: bool, mission_type: int):
        if mission_type != mav.MAV_MISSION_TYPE_MISSION or not 0 <= seq < len(self.items):
            return m.mission_ack_encode(*src, mav.MAV_MISSION_INVALID_SEQUENCE, mission_type)
        it = self.items[seq]
        if as_int:
            return m.mission_item_int_encode(*src, it.seq, it.frame, it.command, 0, it.autocontinue, *it.params,
                                             it.x, it.y, it.z, mission_type)
        return m.mission_item_encode(*src, it.seq, it.frame, it.command, 0, it.autocontinue, *it.params,
                                     it.x / 1e7, it.y / 1e7, it.z, mission_type)

    def _start_upload(self, m, link_name: str, src, count: int, mission_type: int, t_s: float) -> list:
        if mission_type != mav.MAV_MISSION_TYPE_MISSION:
            return [m.mission_ack_encode(*src, mav.MAV_MISSION_UNSUPPORTED, mission_type)]
        if count > MAX_ITEMS:
            return [m.mission_ack_encode(*src, mav.MAV_MISSION_NO_SPACE, mission_type)]
        if count == 0:
            self.items = []
            self.uploads.pop(link_name, None)
            return [m.mission_ack_encode(*src, mav.MAV_MISSION_ACCEPTED, mission_type)]
        self.uploads[link_name] = Upload(src, count, asked_t_s=t_s)
        return [m.mission_request_int_encode(*src, 0, mission_type)]

    def _take_item(self, m, link_name: str, src, msg, t_s: float) -> list:
        up = self.uploads.get(link_name)
        if up is None or up.partner != src:
            return [m.mission_ack_encode(*src, mav.MAV_MISSION_DENIED, mav.MAV_MISSION_TYPE_MISSION)]
        if msg.seq != len(up.items):               # a repeat or one ahead: ask again for the one expected
            return [m.mission_request_int_encode(*src, len(up.items), mav.MAV_MISSION_TYPE_MISSION)]
        problem = _problem(msg)
        if problem is not None:
            del self.uploads[link_name]
            return [m.mission_ack_encode(*src, problem, mav.MAV_MISSION_TYPE_MISSION)]
        scale = 1e7 if msg.get_type() == "MISSION_ITEM" and msg.frame != mav.MAV_FRAME_MISSION else 1
        up.items.append(Item(msg.seq, msg.frame, msg.command, msg.autocontinue,
                             (msg.param1, msg.param2, msg.param3, msg.param4), int(round(msg.x * scale)),
                             int(round(msg.y * scale)), msg.z))
        up.asked_t_s, up.tries = t_s, 0
        if len(up.items) < up.count:
            return [m.mission_request_int_encode(*src, len(up.items), mav.MAV_MISSION_TYPE_MISSION)]
        self.items = up.items
        del self.uploads[link_name]
        return [m.mission_ack_encode(*src, mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_MISSION)]

    def retries(self, links: dict, t_s: float) -> list[tuple[object, object]]:
        """(link, message) re-requests of items overdue, or the upload's end after the last try."""
        out = []
        for name, up in list(self.uploads.items()):
            if t_s - up.asked_t_s < REQUEST_TIMEOUT_S:
                continue
            link = links[name]
            up.tries, up.asked_t_s = up.tries + 1, t_s
            if up.tries > REQUEST_RETRIES:
                del self.uploads[name]
                out.append((link, link.mav.mission_ack_encode(*up.partner, mav.MAV_MISSION_OPERATION_CANCELLED,
                                                              mav.MAV_MISSION_TYPE_MISSION)))
            else:
                out.append((link, link.mav.mission_request_int_encode(*up.partner, len(up.items),
                                                                      mav.MAV_MISSION_TYPE_MISSION)))
        return out


def _problem(msg) -> int | None:
    """Why an item is refused (a MAV_MISSION_RESULT), or None."""
    if msg.command not in COMMANDS:
        return mav.MAV_MISSION_UNSUPPORTED
    if msg.frame not in FRAMES:
        return mav.MAV_MISSION_UNSUPPORTED_FRAME
    if not all(math.isfinite(v) or math.isnan(v) for v in (msg.param1, msg.param2, msg.param3, msg.param4)):
        return mav.MAV_MISSION_INVALID
    if not math.isfinite(msg.z):
        return mav.MAV_MISSION_INVALID_PARAM7
    if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
        return mav.MAV_MISSION_INVALID_PARAM5_X
    if msg.frame != mav.MAV_FRAME_MISSION and msg.command in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LAND,
                                                               mav.MAV_CMD_NAV_TAKEOFF):
        scale = 1e7 if msg.get_type() == "MISSION_ITEM" else 1
        if abs(msg.x * scale) > 900_000_000:
            return mav.MAV_MISSION_INVALID_PARAM5_X
        if abs(msg.y * scale) > 1_800_000_000:
            return mav.MAV_MISSION_INVALID_PARAM6_Y
    return None
