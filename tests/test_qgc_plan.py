"""ground_station/reports/qgc_plan.py: a plan as QGroundControl's plan file."""
import json

import numpy as np
import pytest

from ground_station.planning.planner import make_plan
from ground_station.reports.qgc_plan import qgc_plan
from protocol.geodesy import PX4_SITL_HOME, to_mission_frame
from protocol.scene import load_scene

from conftest import ROOT

pytestmark = pytest.mark.unit
PLAN = make_plan(load_scene(ROOT / "scenes" / "paper.yaml"))
# QGroundControl's documented plan format (docs: "Plan File Format")
TOP, MISSION = {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"}, {
    "version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed", "plannedHomePosition", "items"}
ITEM = {"type", "autoContinue", "command", "doJumpId", "frame", "params"}


@pytest.mark.parametrize("member", [0, 1])
def test_each_uav_gets_its_poses_as_waypoints_with_heading_and_capture(member):
    uav = PLAN.uavs[member]
    doc = json.loads(json.dumps(qgc_plan(PLAN, uav, PX4_SITL_HOME)))
    assert TOP <= doc.keys() and doc["fileType"] == "Plan" and MISSION <= doc["mission"].keys()
    items = doc["mission"]["items"]
    assert all(ITEM <= it.keys() and len(it["params"]) == 7 for it in items)
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    assert items[0]["command"] == 22 and items[-1]["command"] == 21, "takeoff first, land last"
    waypoints = [it for it in items if it["command"] == 16]
    assert len(waypoints) == len(PLAN.order)
    for it, cid in zip(waypoints, PLAN.order):
        pose = PLAN.constellation(cid).poses[member]
        n, e, _ = to_mission_frame(PX4_SITL_HOME, it["params"][4], it["params"][5])
        assert np.hypot(n - pose.north_m, e - pose.east_m) < 0.01 and it["params"][3] == pose.yaw_deg
        assert it["params"][6] == PLAN.altitude_m(pose) and it["frame"] == 3, "at the pose's altitude above home"
    captures = [it["params"][3] for it in items if it["command"] == 2000]
    assert captures == [cid + 1 for cid in PLAN.order]
    pitches = [it["params"][0] for it in items if it["command"] == 1000]
    assert pitches == [PLAN.constellation(cid).poses[member].gimbal_pitch_deg for cid in PLAN.order], \
        "the gimbal pointed before each capture"


def test_the_fence_is_a_circle_around_the_start():
    circle = qgc_plan(PLAN, 1, PX4_SITL_HOME)["geoFence"]["circles"][0]
    assert circle["inclusion"] and circle["circle"]["radius"] == PLAN.fence_m
