"""A CSV file in the run folder, written row by row by one process."""
from __future__ import annotations

import csv
from pathlib import Path


class CsvLog:
    def __init__(self, path: str | Path, columns: list[str], flush_every: int = 20) -> None:
        self._file = open(path, "w", newline="")
        self._writer = csv.writer(self._file)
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
