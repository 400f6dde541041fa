"""ground_station/reports/mission_recording.py: a run folder as mission.mcap, read back
with the mcap reader and decoded with Foxglove's own protobuf schemas."""
import math

import numpy as np
import pytest

from ground_station.reports.mission_recording import write_recording
from protocol.run_log import CsvLog

from test_capture_quality import PLAN, SCENE, _run

pytestmark = pytest.mark.unit


def _decode(schema, data):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(data)


def test_a_run_folder_becomes_a_recording_of_foxglove_messages(tmp_path):
    run = _run(tmp_path, PLAN, SCENE, [0])
    t = np.arange(0.0, 20.0, 0.05)
    truth = CsvLog(run / "truth.csv", ["t_s", "uav", "north_m", "east_m", "down_m", "vn_m_s", "ve_m_s", "vd_m_s",
                                       "roll_deg", "pitch_deg", "yaw_deg"])
    for uav in (1, 2):
        nav = CsvLog(run / f"navigation_uav{uav}.csv", ["t_s", "north_m", "east_m", "down_m", "vn_m_s", "ve_m_s",
                                                        "vd_m_s"])
        for k in t:
            truth.row(float(k), uav, float(k), 10.0 * uav, -20.0, 1.0, 0.0, 0.0, 0.0, 0.0, 90.0)
            if round(k * 20) % 2 == 0:
                nav.row(float(k), float(k) + 0.5, 10.0 * uav, -20.0, 1.0, 0.0, 0.0)
        nav.close()
    truth.close()
    battery = CsvLog(run / "battery.csv", ["t_s", "uav", "remaining_pct", "voltage_v", "current_a"])
    for k in t:
        battery.row(float(k), 1, 100.0 - k, 16.0, 20.0)
    battery.close()
    path = write_recording(run, PLAN)
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        reader = make_reader(f)
        got = {}
        for schema, channel, message in reader.iter_messages():
            assert schema.name.startswith("foxglove.") and schema.encoding == "protobuf", channel.topic
            got.setdefault(channel.topic, []).append((message.log_time, _decode(schema, message.data)))
    assert len(got["/uav/1/truth"]) == len(t) and len(got["/uav/2/believed"]) == len(t) // 2
    ns, tf = got["/uav/1/truth"][100]
    assert ns == pytest.approx(5e9) and (tf.translation.x, tf.translation.y, tf.translation.z) == \
        pytest.approx((10.0, 5.0, 20.0)), "east, north, up"
    yaw = 2 * math.atan2(tf.rotation.z, tf.rotation.w)
    assert yaw == pytest.approx(0.0, abs=1e-9), "heading east (90 deg) is ENU's x axis"
    fix = got["/uav/1/gnss"][0][1]
    assert abs(fix.latitude - 47.397742) < 1e-3 and fix.altitude > 488.0
    assert [len(got[f"/uav/{u}/camera/image"]) for u in (1, 2)] == [1, 1]
    assert got["/uav/1/camera/image"][0][1].format == "png" and got["/uav/1/camera/calibration"][0][1].width > 0
    charge = got["/uav/1/battery"]
    assert len(charge) == 20 and (charge[5][1].x, charge[5][1].y, charge[5][1].z) == pytest.approx((95.0, 16.0, 20.0))
    scene = got["/scene"][0][1]
    assert {e.id for e in scene.entities} >= {"building-0", "walls", "constellation-0"}
    assert (run / "mission.layout.json").exists()
