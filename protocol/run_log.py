"""A CSV file in the run folder, written row by row by one process."""
from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path


class CsvLog:
    """``append``: go on after the rows of the same file from an earlier process (a
    restart), its last row cut if it ended mid-row; a file with other columns is
    started afresh."""

    def __init__(self, path: str | Path, columns: list[str], flush_every: int = 20, append: bool = False) -> None:
        goes_on = append and _whole_rows(Path(path), columns)
        self._file = open(path, "a" if goes_on else "w", newline="")
        self._writer = csv.writer(self._file)
        if not goes_on:
            self._writer.writerow(columns)
        self._flush_every, self._pending = flush_every, 0

    def row(self, *values) -> None:
        self._writer.writerow([f"{v:.4f}" if isinstance(v, float) else v for v in values])
        self._pending += 1
        if self._pending >= self._flush_every:
            self._file.flush()
            self._pending = 0

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def _whole_rows(path: Path, columns: list[str]) -> bool:
    """Whether ``path`` is a CSV log with these columns; cut after its last whole row."""
    try:
        with open(path, "rb+") as f:
            if f.readline().decode(errors="replace").rstrip("\r\n") != ",".join(columns):
                return False
            size = f.seek(0, os.SEEK_END)
            f.seek(max(0, size - 65536))
            tail = f.read()
            f.truncate(size - len(tail) + tail.rfind(b"\n") + 1)
            return True
    except FileNotFoundError:
        return False


@dataclass(frozen=True)
class RunFiles:
    """Where a process writes its run files: the folder (None: nowhere), the suffix of
    their names, and whether they go on after an earlier process's (a restart)."""
    folder: Path | None
    suffix: str = ""
    append: bool = False

    def log(self, stem: str, columns: list[str], flush_every: int = 20) -> CsvLog | None:
        if self.folder is None:
            return None
        return CsvLog(self.folder / f"{stem}{self.suffix}.csv", columns, flush_every, self.append)
