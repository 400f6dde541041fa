"""A plan as QGroundControl's plan file (``.plan``, JSON), one per UAV, for a look at the
mission in QGroundControl before it is flown: a takeoff at the UAV's start, its pose
of every constellation in its team's order as a waypoint at the flight altitude with
its heading and the 2 s hold of a capture, an image capture there, and the landing
at its last pose, and the plan's fence as a circle around its start. Positions are
geodetic around the plan's origin (or a given one).
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

from protocol.geodesy import to_geodetic
from protocol.plan import Plan, Pose
from protocol.scene import Origin

CAPTURE_HOLD_S = 2.0
FIRMWARE_PX4, VEHICLE_QUADROTOR = mav.MAV_AUTOPILOT_PX4, mav.MAV_TYPE_QUADROTOR
ALTITUDE_RELATIVE = 1          # QGC's AltitudeMode: relative to home


def _item(jump_id: int, command: int, params: list, frame: int = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
          altitude_m: float | None = None) -> dict:
    item = {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": jump_id, "frame": frame,
            "params": params}
    if altitude_m is not None:
        item.update({"AMSLAltAboveTerrain": None, "Altitude": altitude_m, "AltitudeMode": ALTITUDE_RELATIVE})
    return item


def qgc_plan(plan: Plan, uav_id: int, origin: Origin) -> dict:
    """QGroundControl's plan file for one UAV of ``plan``."""
    team, member = plan.team_of(uav_id)
    start = team.start[member]
    lat0, lon0, _ = to_geodetic(origin, start[0], start[1])
    poses = [c.poses[member] for c in (plan.constellation(i) for i in team.order)]
    alt = plan.flight_altitude_m
    items = [_item(1, mav.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, None, float(lat0), float(lon0), alt], altitude_m=alt)]
    for k, (cid, pose) in enumerate(zip(team.order, poses)):
        lat, lon, pose_alt = _waypoint(plan, origin, pose)
        items.append(_item(len(items) + 1, mav.MAV_CMD_NAV_WAYPOINT,
                           [CAPTURE_HOLD_S, 0, 0, pose.yaw_deg, lat, lon, pose_alt], altitude_m=pose_alt))
        items.append(_item(len(items) + 1, mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                           [pose.gimbal_pitch_deg, None, None, None, 0, 0, 0], frame=mav.MAV_FRAME_MISSION))
        items.append(_item(len(items) + 1, mav.MAV_CMD_IMAGE_START_CAPTURE, [0, 0, 1, cid + 1, 0, 0, 0],
                           frame=mav.MAV_FRAME_MISSION))
    if poses:
        lat, lon, _ = _waypoint(plan, origin, poses[-1])
        items.append(_item(len(items) + 1, mav.MAV_CMD_NAV_LAND, [0, 0, 0, None, lat, lon, 0], altitude_m=0))
    return {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": FIRMWARE_PX4, "vehicleType": VEHICLE_QUADROTOR,
                    "cruiseSpeed": plan.transition.speed_m_s, "hoverSpeed": plan.transition.speed_m_s,
                    "globalPlanAltitudeMode": ALTITUDE_RELATIVE,
                    "plannedHomePosition": [float(lat0), float(lon0), origin.alt_amsl_m], "items": items},
        "geoFence": {"version": 2, "polygons": [], "circles": [] if plan.fence_m is None else [
            {"version": 1, "inclusion": True, "circle": {"center": [float(lat0), float(lon0)], "radius": plan.fence_m}}]},
        "rallyPoints": {"version": 2, "points": []},
    }


def _waypoint(plan: Plan, origin: Origin, pose: Pose) -> tuple[float, float, float]:
    alt = plan.altitude_m(pose)
    if pose.lat_deg is not None and pose.lon_deg is not None:
        return pose.lat_deg, pose.lon_deg, alt
    lat, lon, _ = to_geodetic(origin, pose.north_m, pose.east_m)
    return float(lat), float(lon), alt
