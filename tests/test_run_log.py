"""protocol/run_log.py: the run folder's CSV logs, and a restarted process's going on."""
import csv

import pytest

from protocol.run_log import CsvLog, RunFiles

pytestmark = pytest.mark.unit
COLUMNS = ["t_s", "north_m"]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_a_restart_goes_on_after_the_whole_rows_of_the_killed_process(tmp_path):
    first = RunFiles(tmp_path).log("navigation", COLUMNS)
    first.row(1.0, 2.0)
    first.close()
    with open(tmp_path / "navigation.csv", "a") as f:
        f.write("2.0000,3.")                     # the killed process's buffer ended mid-row
    again = RunFiles(tmp_path, append=True).log("navigation", COLUMNS)
    again.row(5.0, 6.0)
    again.close()
    assert _rows(tmp_path / "navigation.csv") == [COLUMNS, ["1.0000", "2.0000"], ["5.0000", "6.0000"]]


def test_a_first_start_or_other_columns_start_the_file_afresh(tmp_path):
    path = tmp_path / "relloc_uav2.csv"
    path.write_text("t_s,other\n1,2\n")
    log = RunFiles(tmp_path, "_uav2", append=True).log("relloc", COLUMNS)
    log.row(1.0, 2.0)
    log.close()
    assert _rows(path) == [COLUMNS, ["1.0000", "2.0000"]], "another file's columns: not mixed with it"
    CsvLog(path, COLUMNS).close()
    assert _rows(path) == [COLUMNS], "without append: afresh"
    assert RunFiles(None).log("relloc", COLUMNS) is None
    fresh = RunFiles(tmp_path, append=True).log("formation", COLUMNS)
    fresh.close()
    assert _rows(tmp_path / "formation.csv") == [COLUMNS], "nothing to go on after: a header"
