"""The sweep's record in OUT: rows.jsonl (the durable log, appended and fsynced per finished run)
and the tables rewritten from it, sweep.csv (grid order, no wall-clock columns) and timings.csv."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

from .. import results
from .grid import Point, canon

TIMING_KEYS = ("pid", "host", "start", "end", "wall_s")


def csv_cell(v) -> str:
    """One value as a CSV cell: empty for None and non-finite numbers, floats exact (repr)."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, (dict, list)):
        return canon(v)
    return str(v)


def write_synced(path: Path, text: str) -> None:
    """Replace `path` by `text` atomically, fsynced before the rename: resume trusts these files
    after a kill or a power cut."""
    results.write_file(path, lambda tmp: tmp.write_text(text), fsync=True)


class Log:
    """rows.jsonl (append + fsync per row), sweep.csv and timings.csv (atomic rewrite).

    rows.jsonl holds one line per run id: `start(redo)` rewrites it without the rows of the runs
    about to be run again (and without a line cut by a kill) before anything is appended, and each
    run of this invocation is appended once, when it has finished."""

    def __init__(self, out: Path, points: list[Point], params: list[str]):
        self.out, self.params = out, params
        self.order = {p.id: p.index for p in points}
        self.rows: dict[str, dict] = {}
        self._fh = None
        log = out / "rows.jsonl"
        if log.exists():
            for line in log.read_text().splitlines():
                try:
                    row = json.loads(line)
                except ValueError:  # a line cut by a kill: the run is redone
                    continue
                if isinstance(row, dict) and "id" in row:
                    self.rows[row["id"]] = row

    def start(self, redo: set[str]) -> None:
        """Forget the rows of the runs in `redo`, rewrite rows.jsonl as one line per kept row
        (only where that changes it), and open it for appending."""
        for run in redo:
            self.rows.pop(run, None)
        log = self.out / "rows.jsonl"
        text = "".join(json.dumps(r, allow_nan=False) + "\n" for r in self.rows.values())
        if not log.exists() or log.read_text() != text:
            write_synced(log, text)
        self._fh = open(log, "a")

    def close(self):
        if self._fh is not None:
            self._fh.close()

    def add(self, row: dict) -> None:
        """Append the row of a run that has finished in this invocation and rewrite the tables."""
        self.rows[row["id"]] = row
        self._fh.write(json.dumps(row, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.write_tables()

    def sorted_rows(self) -> list[dict]:
        big = len(self.order)
        return sorted(self.rows.values(), key=lambda r: (self.order.get(r["id"], big), r["id"]))

    def write_tables(self) -> None:
        rows = self.sorted_rows()
        params = list(self.params)
        for r in rows:  # rows kept from an earlier grid may have other parameters
            params += [k for k in r.get("params", {}) if k not in params]
        metric_cols: list[str] = []
        seen = set()
        for r in rows:
            for k in r.get("metrics", {}):
                if k not in seen:
                    seen.add(k)
                    metric_cols.append(k)
        header = ["id", *params, "seed", "status", "error", *metric_cols]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        for r in rows:
            p, m = r.get("params", {}), r.get("metrics", {})
            w.writerow([r["id"], *[csv_cell(p.get(k)) for k in params], r["seed"], r["status"], r.get("error", ""),
                        *[csv_cell(m.get(k)) for k in metric_cols]])
        write_synced(self.out / "sweep.csv", buf.getvalue())
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["id", *TIMING_KEYS])
        for r in rows:
            t = r.get("_timing") or {}
            w.writerow([r["id"], *[csv_cell(t.get(k)) for k in TIMING_KEYS]])
        write_synced(self.out / "timings.csv", buf.getvalue())


def read_csv(path) -> list[dict]:
    """sweep.csv as a list of dicts (strings; empty cells "")."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
