"""Pedestrian trajectory tables (ETH/UCY text files and the user's own CSV) cut into windows.

Accepted formats, one file or a folder of them (`*.txt`, `*.tsv`, `*.csv`, searched recursively):

* ETH/UCY-style text: whitespace-separated `frame id x y` rows (no header; blank lines and lines
  starting with `#` are skipped). `frame` is an integer-valued frame number; the frame step
  (10 in ETH/UCY) is the most common spacing of the file's frames, and `dt` (s) is the time of one
  such step (default 0.4 s, ETH/UCY's 2.5 Hz).
* CSV with a header naming the columns `t` (seconds) or `frame`, then `id`, `x`, `y` (metres);
  other columns are ignored. With `t`, `dt` is inferred from the spacing of the time stamps when
  not given, and checked against it when given.

A window is `obs + pred` frames exactly `dt` apart in which the agent is present in every frame:
when a scene has no annotation for a while, no window spans the gap, so each track is split there
(the standard Social-GAN protocol's "consecutive frames present in the file" spans such gaps,
which inflates the error of every predictor). Without gaps the windows are those of the standard
protocol (stride one frame, every agent present in all frames of a window counts). Duplicate
(frame, id) rows, non-finite values, empty files and inputs with no complete window are errors
naming the file (and the line).
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ETHUCY_DT = 0.4  # s per ETH/UCY frame step (10 frame numbers)
SUFFIXES = (".txt", ".tsv", ".csv")
MAX_PLAUSIBLE_SPEED = 3.0  # m/s: a median speed above this suggests mm or cm, not m


@dataclass
class Windows:
    """obs (A, T_obs, 2), future (A, T_pred, 2) in metres; neighbours (A, M, T_obs, 2): the
    positions of the other agents of the same window relative to the agent (NaN-padded to the
    largest M); files (A,) the source file of each window; dt the frame step in s."""

    obs: np.ndarray
    future: np.ndarray
    neighbours: np.ndarray
    files: np.ndarray
    dt: float

    def __len__(self) -> int:
        return int(self.obs.shape[0])


@dataclass
class TrajectoryTable:
    """One file's rows: step (R,) integer time index (time = step · dt), ids (R,), xy (R, 2) m,
    lines (R,) 1-based line numbers in the file."""

    path: Path
    step: np.ndarray
    ids: np.ndarray
    xy: np.ndarray
    lines: np.ndarray
    dt: float
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.step.shape[0])

    def as_frames(self) -> np.ndarray:
        """(R, 4) float array [step, id, x, y]."""
        return np.column_stack([self.step, self.ids, self.xy]).astype(np.float64)


# ------------------------------------------------------------------------------------ reading
def _parse_text(path: Path) -> tuple[np.ndarray, np.ndarray, str]:
    """(R, 4) values and (R,) line numbers of a whitespace-separated `frame id x y` file."""
    rows, lines = [], []
    for no, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 4:
            raise ValueError(
                f"{path}, line {no}: expected 4 columns (frame id x y), got {len(parts)}"
            )
        try:
            rows.append([float(p) for p in parts])
        except ValueError as exc:
            raise ValueError(
                f"{path}, line {no}: not a row of 'frame id x y' numbers: {s[:60]!r}"
            ) from exc
        lines.append(no)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4), np.asarray(lines, int), "frame"


def _parse_csv(path: Path) -> tuple[np.ndarray, np.ndarray, str]:
    """Values [time, id, x, y] with the time column's kind ("t" or "frame")."""
    with open(path, newline="", errors="replace") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise ValueError(f"{path}: empty file (expected a header t|frame,id,x,y)")
        names = [h.strip().lower() for h in header]
        time_col = "t" if "t" in names else "frame" if "frame" in names else None
        missing = [c for c in ("id", "x", "y") if c not in names]
        if time_col is None or missing:
            need = ["t or frame"] * (time_col is None) + missing
            raise ValueError(
                f"{path}: the CSV header {header} lacks the column(s) {', '.join(need)} "
                "(expected t (s) or frame, id, x, y (m))"
            )
        cols = [names.index(c) for c in (time_col, "id", "x", "y")]
        rows, lines = [], []
        for rec in reader:
            if not rec or all(not c.strip() for c in rec):
                continue
            no = reader.line_num
            try:
                rows.append([float(rec[c]) for c in cols])
            except (ValueError, IndexError) as exc:
                raise ValueError(f"{path}, line {no}: not a row of numbers: {rec[:6]}") from exc
            lines.append(no)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4), np.asarray(lines, int), time_col


def _mode_spacing(values: np.ndarray) -> float:
    """Most common positive spacing of the sorted unique values (ties: the smallest)."""
    d = np.diff(np.unique(values))
    d = d[d > 0]
    if d.size == 0:
        return float("nan")
    keys, counts = np.unique(np.round(d, 9), return_counts=True)
    return float(keys[np.argmax(counts)])


def read_table(path: str | Path, dt: float | None = None) -> TrajectoryTable:
    """Read one trajectory file (see the module docstring) onto an integer step grid.

    Raises ValueError naming the file (and line) for malformed rows, non-finite values,
    duplicate (frame, id) rows, stamps off the dt grid, or an empty file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"trajectory file not found: {path}")
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt}")
    values, lines, kind = _parse_csv(path) if path.suffix.lower() == ".csv" else _parse_text(path)
    if len(values) == 0:
        raise ValueError(f"{path}: no trajectory rows")
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        raise ValueError(f"{path}, line {lines[np.argmax(bad)]}: contains NaN or inf")
    time, ids, xy = values[:, 0], values[:, 1], values[:, 2:4]
    notes: list[str] = []
    if kind == "t":
        spacing = _mode_spacing(time)
        if dt is None:
            if not np.isfinite(spacing):
                raise ValueError(f"{path}: a single time stamp; give dt")
            dt = spacing
        elif np.isfinite(spacing) and abs(spacing - dt) > 1e-3 * dt:
            raise ValueError(
                f"{path}: dt = {dt:g} s does not match the time stamps, which are "
                f"{spacing:g} s apart"
            )
        step_f = (time - time.min()) / dt
    else:
        unit = _mode_spacing(time)
        unit = 1.0 if not np.isfinite(unit) else unit
        dt = ETHUCY_DT if dt is None else dt
        step_f = (time - time.min()) / unit
    step = np.round(step_f)
    off = np.abs(step_f - step) > 1e-3
    if off.any():
        i = int(np.argmax(off))
        what = f"t = {time[i]:g} s" if kind == "t" else f"frame {time[i]:g}"
        grid = f"dt = {dt:g} s" if kind == "t" else f"every {unit:g} frames"
        raise ValueError(
            f"{path}, line {lines[i]}: {what} is not on the grid of the file's step ({grid})"
        )
    step = step.astype(np.int64)
    order = np.lexsort((step, ids))
    dup = (np.diff(step[order]) == 0) & (np.diff(ids[order]) == 0)
    if dup.any():
        j = int(np.argmax(dup))
        a, b = sorted((lines[order[j]], lines[order[j + 1]]))
        raise ValueError(
            f"{path}, line {b}: duplicate row for id {ids[order[j]]:g} at "
            f"{'t' if kind == 't' else 'frame'} {time[order[j]]:g} (first at line {a})"
        )
    table = TrajectoryTable(path, step, ids, xy, lines, float(dt), notes)
    speed = median_speed(table)
    if np.isfinite(speed) and speed > MAX_PLAUSIBLE_SPEED:
        msg = (
            f"{path}: median walking speed {speed:.1f} m/s is implausible for people "
            f"(positions in mm or cm instead of m? dt = {dt:g} s right?)"
        )
        notes.append(msg)
        warnings.warn(msg, stacklevel=2)
    return table


def median_speed(table: TrajectoryTable) -> float:
    """Median speed (m/s) over steps where an id is present at consecutive grid steps."""
    order = np.lexsort((table.step, table.ids))
    s, i, p = table.step[order], table.ids[order], table.xy[order]
    ok = (np.diff(s) == 1) & (np.diff(i) == 0)
    if not ok.any():
        return float("nan")
    return float(np.median(np.linalg.norm(np.diff(p, axis=0)[ok], axis=1)) / table.dt)


def trajectory_files(path: str | Path) -> list[Path]:
    """The trajectory files of a file or folder (sorted); raises when there are none."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise FileNotFoundError(f"no trajectory file or folder {path}")
    files = sorted(p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in SUFFIXES)
    if not files:
        raise ValueError(f"{path} holds no trajectory files ({', '.join(SUFFIXES)})")
    return files


# ------------------------------------------------------------------------------------ windows
def sequences(
    data: np.ndarray, obs_len: int = 8, pred_len: int = 12, min_agents: int = 1
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Windows of one file's rows `data` (R, 4) [step, id, x, y] with integer-valued steps:
    obs (A, obs_len, 2), future (A, pred_len, 2) and, per window, the other qualifying agents'
    observed positions relative to the agent (M, obs_len, 2).

    A window covers `obs_len + pred_len` consecutive steps, all present in the data (so none
    spans a gap), and keeps every agent present at each of them."""
    if obs_len < 2 or pred_len < 1:
        raise ValueError(f"need obs >= 2 and pred >= 1 frames, got {obs_len} and {pred_len}")
    seq_len = obs_len + pred_len
    empty: tuple[np.ndarray, np.ndarray, list[np.ndarray]] = (
        np.zeros((0, obs_len, 2)),
        np.zeros((0, pred_len, 2)),
        [],
    )
    if len(data) == 0:
        return empty
    steps = np.unique(data[:, 0])
    order = np.argsort(data[:, 0], kind="stable")
    rows = data[order]
    bounds = np.searchsorted(rows[:, 0], steps, side="left")
    bounds = np.append(bounds, len(rows))
    obs, fut, neigh = [], [], []
    for start in range(0, len(steps) - seq_len + 1):
        if steps[start + seq_len - 1] - steps[start] != seq_len - 1:
            continue  # the window would span a gap in time
        chunk = rows[bounds[start] : bounds[start + seq_len]]
        ids, counts = np.unique(chunk[:, 1], return_counts=True)
        full = ids[counts == seq_len]  # (frame, id) is unique, so present at every step
        if len(full) < min_agents:
            continue
        sel = chunk[np.isin(chunk[:, 1], full)]
        sel = sel[np.lexsort((sel[:, 0], sel[:, 1]))]
        arr = sel[:, 2:4].reshape(len(full), seq_len, 2)
        for a in range(len(arr)):
            obs.append(arr[a, :obs_len])
            fut.append(arr[a, obs_len:])
            neigh.append(np.delete(arr, a, axis=0)[:, :obs_len] - arr[a, None, :obs_len])
    if not obs:
        return empty
    return np.stack(obs), np.stack(fut), neigh


def windows_of(tables: Sequence[TrajectoryTable], obs: int = 8, pred: int = 12) -> Windows:
    """The windows of several files (their dt must agree)."""
    dts = {round(t.dt, 9) for t in tables}
    if len(dts) > 1:
        raise ValueError(f"the files have different time steps: {sorted(dts)} s")
    o, f, n, src = [], [], [], []
    for t in tables:
        a, b, c = sequences(t.as_frames(), obs, pred)
        o.append(a)
        f.append(b)
        n.extend(c)
        src.extend([t.path.name] * len(a))
    o_arr = np.concatenate(o) if o else np.zeros((0, obs, 2))
    f_arr = np.concatenate(f) if f else np.zeros((0, pred, 2))
    M = max((len(x) for x in n), default=0)
    neighbours = np.full((len(o_arr), M, obs, 2), np.nan)
    for i, x in enumerate(n):
        neighbours[i, : len(x)] = x
    dt = tables[0].dt if tables else ETHUCY_DT
    return Windows(o_arr, f_arr, neighbours, np.asarray(src), dt)


def load_trajectories(
    path: str | Path, *, dt: float | None = None, obs: int = 8, pred: int = 12
) -> Windows:
    """All windows of a trajectory file or folder; raises ValueError when there are none."""
    tables = [read_table(p, dt) for p in trajectory_files(path)]
    w = windows_of(tables, obs, pred)
    if len(w) == 0:
        raise ValueError(no_window_message(path, obs, pred, tables))
    return w


def no_window_message(
    path: str | Path, obs: int, pred: int, tables: Sequence[TrajectoryTable]
) -> str:
    dt = tables[0].dt if tables else ETHUCY_DT
    return (
        f"{path}: no window of {obs} + {pred} frames ({dt:g} s apart) in which an agent is "
        "present at every frame: tracks are shorter than that or split by gaps (change --obs, "
        "--pred or --dt)"
    )
