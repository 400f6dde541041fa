"""The ground-truth record of a run (design.md run folder): truth.csv, captures.csv,
camera.csv, battery.csv. Rows are flushed at least once a second and on close."""
from __future__ import annotations

import csv
import time
from pathlib import Path

TRUTH_COLUMNS = ["t_s", "uav", "north_m", "east_m", "down_m", "vn_m_s", "ve_m_s", "vd_m_s",
                 "roll_deg", "pitch_deg", "yaw_deg"]
CAPTURE_COLUMNS = ["constellation", "t_s", "uav", "north_m", "east_m", "down_m", "yaw_deg",
                   "nav_error_m"]          # the largest horizontal GNSS bias of that UAV over the last minute
CAMERA_COLUMNS = ["t_s", "uav", "north_m", "east_m", "down_m", "roll_deg", "pitch_deg", "yaw_deg"]
BATTERY_COLUMNS = ["t_s", "uav", "remaining_pct", "voltage_v", "current_a"]


class CsvLog:
    def __init__(self, path: Path, columns: list[str]) -> None:
        self._file = open(path, "w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(columns)
        self._last_flush = time.monotonic()

    def write(self, row: list) -> None:
        self._writer.writerow([f"{v:.4f}" if isinstance(v, float) else v for v in row])
        if time.monotonic() - self._last_flush > 1.0:
            self.flush()

    def flush(self) -> None:
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        self._file.close()


class TruthLog:
    """All the simulator's ground-truth files in one folder."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.truth = CsvLog(self.folder / "truth.csv", TRUTH_COLUMNS)
        self.captures = CsvLog(self.folder / "captures.csv", CAPTURE_COLUMNS)
        self.camera = CsvLog(self.folder / "camera.csv", CAMERA_COLUMNS)
        self.battery = CsvLog(self.folder / "battery.csv", BATTERY_COLUMNS)

    def close(self) -> None:
        for log in (self.truth, self.captures, self.camera, self.battery):
            log.close()
