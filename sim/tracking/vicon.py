"""Vicon exports: Nexus (Trajectories, Segments) and Tracker (Objects) CSV. The layout is
described in :mod:`.readers`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._csv import _cell, _content, _data_row, _err, _is_blank, _number, _rows, _values
from .model import ANGLE_TO_RAD, LENGTH_TO_M, Capture, Series, TrackingFormatError

VICON_SECTIONS = {"trajectories": "markers", "segments": "bodies", "objects": "bodies"}
VICON_OTHER_SECTIONS = ("devices", "model outputs", "joints", "events", "global events")


def _vicon_name(raw: str) -> str:
    for prefix in ("Global Angle ", "Global Position ", "Global Translation "):
        if raw.startswith(prefix):
            return raw[len(prefix):]
    return raw


def _section_titles(path: Path) -> list[tuple[int, str]]:
    titles = []
    known = set(VICON_SECTIONS) | set(VICON_OTHER_SECTIONS)
    for line, cells in _rows(path):
        if cells and cells[0].lower() in known and _is_blank(cells[1:]):
            titles.append((line, cells[0].lower()))
    return titles


def _vicon_groups(path, kind, title, names, axis, units, names_line, axis_line, units_line):
    """{subject or segment name: {axis letter: (column, scale to m)}} from the section's name,
    axis and units rows; the rotation columns of objects are checked and skipped."""
    wanted = ("X", "Y", "Z") if kind == "markers" else ("TX", "TY", "TZ")
    rotations = () if kind == "markers" else ("RX", "RY", "RZ")
    groups: dict[str, dict[str, tuple[int, float]]] = {}
    current = None
    for j in range(2, len(axis)):
        if _cell(names, j):
            current = _vicon_name(_cell(names, j))
        a = axis[j].upper()
        if a not in wanted and a not in rotations:
            continue
        if current is None:
            raise _err(path, names_line, f"expected a subject name at or before this column "
                                         f"(above {axis[j]})", j + 1)
        unit = _cell(units, j).lower()
        what = f"{axis[j]} of {current}"
        if a in rotations:
            if unit not in ANGLE_TO_RAD:
                raise _err(path, units_line, f"expected an angle unit (deg or rad), got {unit!r}",
                           j + 1, what)
            continue
        if unit not in LENGTH_TO_M:
            raise _err(path, units_line, f"expected a length unit (mm, cm or m), got {unit!r}",
                       j + 1, what)
        groups.setdefault(current, {})[a[-1]] = (j, LENGTH_TO_M[unit])
    if not groups:
        raise _err(path, axis_line, f"no {'/'.join(wanted)} columns in the {title.title()} "
                                    "section")
    return groups


def _vicon_series(groups, kind, t, v) -> list:
    """One Series per marker (markers) or per robot (objects: the subject when it has one
    segment, else each segment)."""
    subjects = [n.split(":", 1)[0] if ":" in n else None for n in groups]
    series = []
    for i, name in enumerate(groups):
        subject = subjects[i]
        if kind == "bodies":
            # one segment per subject: the robot is the subject; several: each segment is one
            label = subject if subject and subjects.count(subject) == 1 else name
            series.append(Series(label, t, v[:, 3 * i:3 * i + 3]))
        else:
            series.append(Series(name, t, v[:, 3 * i:3 * i + 3], subject))
    return series


def read_vicon(path: Path) -> Capture:
    titles = _section_titles(path)
    usable = [(line, t) for line, t in titles if t in VICON_SECTIONS]
    if not usable:
        found = ", ".join(t.title() for _, t in titles) or "no section title"
        raise TrackingFormatError(f"{path}: no Trajectories, Segments or Objects section (found "
                                  f"{found}): export the markers' trajectories or the objects")
    bodies = [(line, t) for line, t in usable if VICON_SECTIONS[t] == "bodies"]
    title_line, title = (bodies or usable)[0]
    kind = VICON_SECTIONS[title]
    rows = _rows(path)
    for line, _ in rows:
        if line == title_line:
            break

    def next_row(expected: str) -> tuple[int, list[str]]:
        got = _content(rows)
        if got is None:
            raise _err(path, title_line, f"the {title.title()} section ends before {expected}")
        return got

    rate_line, rate_cells = next_row("its frame rate")
    rate = _number(path, rate_line, rate_cells, 0, "the frame rate", "the frame rate in Hz")
    if not (rate > 0 and math.isfinite(rate)):
        raise _err(path, rate_line, f"expected a frame rate > 0 Hz, got {rate_cells[0]!r}", 1,
                   "the frame rate")
    names_line, names = next_row("the subject names")
    axis_line, axis = next_row("the 'Frame,Sub Frame,...' header")
    if [c.lower() for c in axis[:2]] != ["frame", "sub frame"]:
        raise _err(path, axis_line, f"expected 'Frame,Sub Frame' here, got "
                                    f"{','.join(axis[:2])!r}", 1)
    units_line, units = next_row("its units row")
    groups = _vicon_groups(path, kind, title, names, axis, units, names_line, axis_line,
                           units_line)
    columns, whats, scales = [], [], []
    for name, cols in groups.items():
        for a in "XYZ":
            if a not in cols:
                raise _err(path, axis_line, f"{name} has no {a} position column", None)
            columns.append(cols[a][0])
            scales.append(cols[a][1])
            whats.append(f"{axis[cols[a][0]]} of {name}")
    frames, values = [], []
    known = set(VICON_SECTIONS) | set(VICON_OTHER_SECTIONS)
    rows.raw = True
    for line, cells in rows:
        row_kind = _data_row(cells)
        if row_kind == "blank" or cells[0].strip().lower() in known:
            break                                        # the section ends
        if row_kind == "comment":
            continue
        frames.append(_number(path, line, cells, 0, "Frame", "a frame number"))
        values.append(_values(path, line, cells, columns, whats, len(axis)))
    if not frames:
        raise _err(path, units_line, f"no data rows in the {title.title()} section")
    f = np.array(frames)
    t = (f - 1.0) / rate
    v = np.array(values, dtype=np.float64).reshape(len(frames), len(columns)) * np.array(scales)
    series = _vicon_series(groups, kind, t, v)
    what = "markers" if kind == "markers" else "objects"
    return Capture(str(path), "vicon", kind, series, "z", rate_hz=rate, first_frame=frames[0],
                   first_time_s=float(t[0]),
                   description=f"Vicon {title.title()} section, {len(series)} {what}, "
                               f"{rate:g} Hz")
