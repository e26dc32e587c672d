"""Machine-readable logs of a run: progress.csv (one row per evaluation), episodes.csv (one
row per finished training episode) and TensorBoard scalars under tb/.

On resume, rows written after the restored checkpoint are dropped (and TensorBoard purges
its events after that step), so a resumed run's logs read like an uninterrupted run's.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from tensorboardX import SummaryWriter

EPISODE_FIELDS = ("step", "return", "success", "collision", "length")
# Training episodes in the moving averages of the progress bar and the reward plot (paper).
WINDOW = 300


class RunLog:
    def __init__(self, run_dir: str | Path, resume_step: int | None = None):
        self.dir = Path(run_dir)
        self.progress_path = self.dir / "progress.csv"
        self.episodes_path = self.dir / "episodes.csv"
        if resume_step is None:
            for path in (self.progress_path, self.episodes_path):
                path.unlink(missing_ok=True)
        else:
            for path in (self.progress_path, self.episodes_path):
                _truncate_after(path, resume_step)
            _reopen(self.progress_path)
        self._progress_fields: list[str] | None = _header(self.progress_path)
        if not self.episodes_path.exists():
            with self.episodes_path.open("w", newline="") as f:
                csv.writer(f).writerow(EPISODE_FIELDS)
        self.tb = SummaryWriter(str(self.dir / "tb"), purge_step=resume_step)

    def episodes(self, rows: list[tuple]) -> None:
        if rows:
            with self.episodes_path.open("a", newline="") as f:
                csv.writer(f).writerows(rows)

    def progress(self, row: dict) -> None:
        if self._progress_fields is None:
            self._progress_fields = list(row)
            with self.progress_path.open("w", newline="") as f:
                csv.DictWriter(f, self._progress_fields).writeheader()
        new = [k for k in row if k not in self._progress_fields]
        if new:  # a run resumed by a newer version logs more columns: widen the file
            self._progress_fields += new
            with self.progress_path.open() as f:
                rows = list(csv.DictReader(f))
            _rewrite(self.progress_path, self._progress_fields, rows)
        with self.progress_path.open("a", newline="") as f:
            csv.DictWriter(f, self._progress_fields).writerow(row)
        step = int(row["step"])
        for key, value in row.items():
            if key != "step" and isinstance(value, (int, float)) and math.isfinite(value):
                self.tb.add_scalar(key, value, step)
        self.tb.flush()

    def close(self) -> None:
        self.tb.close()


def read_episodes(run_dir: str | Path) -> dict[str, list[float]]:
    """episodes.csv as columns."""
    with (Path(run_dir) / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in EPISODE_FIELDS}


def last_progress_row(run_dir: str | Path) -> dict[str, float | str]:
    """The last row of progress.csv, as numbers (a column of text, `stopped`, as text)."""
    with (Path(run_dir) / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    return {k: _number(v) if k != "stopped" else v for k, v in rows[-1].items()}


def progress_column(run_dir: str | Path, name: str) -> list[float]:
    """One column of progress.csv, as numbers ([] where the file or the column is not)."""
    path = Path(run_dir) / "progress.csv"
    if not path.exists():
        return []
    with path.open() as f:
        return [_number(r[name]) for r in csv.DictReader(f) if r.get(name) is not None]


def stopped(run_dir: str | Path) -> str:
    """The last progress row's `stopped` ("" where the run goes on, or has no log)."""
    path = Path(run_dir) / "progress.csv"
    if not path.exists():
        return ""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return (rows[-1].get("stopped") or "") if rows else ""


def _number(text: str) -> float:
    return float(text) if text not in ("", "nan") else float("nan")


def _reopen(path: Path) -> None:
    """Clear the `stopped` of progress.csv's last row: a resumed run goes on from there,
    and its log reads as an uninterrupted run's."""
    if not path.exists():
        return
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if rows and rows[-1].get("stopped"):
        rows[-1]["stopped"] = ""
        _rewrite(path, list(rows[0]), rows)


def _header(path: Path) -> list[str] | None:
    if not path.exists():
        return None
    with path.open() as f:
        return next(csv.reader(f), None)


def _truncate_after(path: Path, step: int) -> None:
    if not path.exists():
        return
    with path.open() as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    col = rows[0].index("step")
    keep = [r for r in rows[1:] if r and int(float(r[col])) <= step]
    _rewrite(path, rows[0], [dict(zip(rows[0], r)) for r in keep])


def _rewrite(path: Path, fields: list[str], rows: list[dict]) -> None:
    """Replace the CSV at `path` atomically (missing entries empty)."""
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fields, restval="")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
