"""OptiTrack exports: Motive CSV (format 1.21 to 1.24) and the row-oriented format 1.1 and the
"Trackable Export Data" before it. The layouts are described in :mod:`.readers`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._csv import _cell, _content, _data_row, _err, _number, _rows, _skippable, _values
from .model import LENGTH_TO_M, Capture, Series, TrackingFormatError

_MOTIVE_LABELS = ("type", "name", "id", "parent")


def _motive_settings(path, meta_line, meta):
    """(settings, format version, length unit, its scale to m, frame rate or None) from the
    'Format Version' row of a Motive 1.2+ export."""
    settings: dict[str, tuple[str, int]] = {}
    for i in range(0, len(meta) - 1, 2):
        if meta[i]:
            settings[meta[i].lower()] = (meta[i + 1], i + 2)
    version = settings.get("format version", ("?", 2))[0]
    unit, unit_col = settings.get("length units", ("Meters", 0))
    if unit.lower() not in LENGTH_TO_M:
        raise _err(path, meta_line, f"expected Meters, Centimeters or Millimeters, got {unit!r}",
                   unit_col, "Length Units")
    scale = LENGTH_TO_M[unit.lower()]
    space, space_col = settings.get("coordinate space", ("Global", 0))
    if space.lower() != "global":
        raise _err(path, meta_line, f"expected Global, got {space!r}: export again with "
                                    "Coordinate Space Global (positions in the capture volume)",
                   space_col, "Coordinate Space")
    rate = None
    for key in ("export frame rate", "capture frame rate"):
        if key in settings:
            try:
                rate = float(settings[key][0])
            except ValueError:
                raise _err(path, meta_line, f"expected the frame rate in Hz, got "
                                            f"{settings[key][0]!r}", settings[key][1],
                           key.title()) from None
            break
    return settings, version, unit, scale, rate


def _motive_header(path, rows, meta_line):
    """(labelled rows {type, name, id: (line, cells)}, the quantity row, the column header's
    line and cells) of the rows between 'Format Version' and the 'Frame,Time,...' header."""
    header: list[tuple[int, list[str]]] = []
    axis_line, axis = None, None
    for line, cells in rows:
        if _skippable(cells):
            continue
        if cells[0].lower() == "frame":
            axis_line, axis = line, cells
            break
        header.append((line, cells))
        if len(header) > 8:
            break
    if axis is None:
        at = header[-1][0] if header else meta_line
        raise _err(path, at, "expected the column header 'Frame,Time (Seconds),...' a few rows "
                             "after 'Format Version' (Type, Name, ID and quantity rows between)"
                             ": export from Motive with the header on")
    labelled: dict[str, tuple[int, list[str]]] = {}
    unlabelled = []
    for line, cells in header:
        label = next((c.lower() for c in cells[:2] if c.lower() in _MOTIVE_LABELS), None)
        if label:
            labelled[label] = (line, cells)
        else:
            unlabelled.append((line, cells))
    quantity = unlabelled.pop() if unlabelled else (axis_line, [])
    for key in ("type", "name", "id"):       # format 1.21 writes these rows without labels
        if key not in labelled and unlabelled:
            labelled[key] = unlabelled.pop(0)
    if "type" not in labelled or "name" not in labelled:
        raise _err(path, axis_line, "expected a Type row and a Name row above the column header "
                                    "(export from Motive with the header on)")
    return labelled, quantity, axis_line, axis


def _motive_columns(path, labelled, quantity, axis_line, axis, first_data):
    """(kind, the X/Y/Z position columns, their descriptions, one label per body or marker):
    rigid bodies when the export has any, else markers."""
    types, names = labelled["type"][1], labelled["name"][1]
    ids = labelled.get("id", (0, []))[1]
    qty = quantity[1]
    groups: dict[str, dict[tuple[str, str], dict[str, int]]] = {"bodies": {}, "markers": {}}
    seen_types = set()
    for j in range(first_data, len(axis)):
        kind = _cell(types, j).lower()
        if kind:
            seen_types.add(_cell(types, j))
        a = axis[j].upper()
        if _cell(qty, j).lower() != "position" or a not in ("X", "Y", "Z"):
            continue
        target = {"rigid body": "bodies", "marker": "markers"}.get(kind)
        if target is None:
            continue
        key = (_cell(names, j), _cell(ids, j))
        if not key[0]:
            raise _err(path, labelled["name"][0], "expected the name of the rigid body or marker"
                                                   " of this Position column, got an empty cell",
                       j + 1)
        groups[target].setdefault(key, {})[a] = j
    kind = "bodies" if groups["bodies"] else "markers"
    chosen = groups[kind]
    if not chosen:
        raise _err(path, quantity[0], "no Rigid Body or Marker Position columns (the Type row has:"
                                      f" {', '.join(sorted(seen_types)) or 'nothing'}): export "
                                      "rigid bodies, or markers")
    name_count: dict[str, int] = {}
    for name, _ in chosen:
        name_count[name] = name_count.get(name, 0) + 1
    columns, whats, labels = [], [], []
    for (name, ident), cols in chosen.items():
        for a in "XYZ":
            if a not in cols:
                raise _err(path, axis_line, f"the Position of {name} has no {a} column",
                           min(cols.values()) + 1, name)
            columns.append(cols[a])
            whats.append(f"{a} of {name} Position")
        labels.append(name if name_count[name] == 1 else f"{name} ({ident})")
    return kind, columns, whats, labels


def read_optitrack(path: Path) -> Capture:
    rows = _rows(path)
    first = _content(rows)
    if first is None:
        raise TrackingFormatError(f"{path}: the file is empty")
    meta_line, meta = first
    if meta[0].lower() in _MOTIVE_ROW_TYPES:
        return _read_motive_rows(path, rows, first)
    if meta[0].lower() != "format version":
        raise _err(path, meta_line, "expected 'Format Version' as the first cell (a Motive CSV "
                                    f"export with its header on), got {meta[0]!r}", 1)
    settings, version, unit, scale, rate = _motive_settings(path, meta_line, meta)
    labelled, quantity, axis_line, axis = _motive_header(path, rows, meta_line)
    lower_axis = [c.lower() for c in axis]
    time_col = next((j for j, c in enumerate(lower_axis) if c in ("time (seconds)", "time")), None)
    if time_col is None:
        raise _err(path, axis_line, f"expected 'Time (Seconds)', got {_cell(axis, 1)!r}", 2,
                   "the time column")
    first_data = time_col + 1 + (1 if _cell(lower_axis, time_col + 1) == "timecode" else 0)
    kind, columns, whats, labels = _motive_columns(path, labelled, quantity, axis_line, axis,
                                                   first_data)
    times, frames, values = [], [], []
    rows.raw = True
    for line, cells in rows:
        if _data_row(cells) != "data":
            continue
        frames.append(_number(path, line, cells, 0, "Frame", "a frame number"))
        times.append(_number(path, line, cells, time_col, axis[time_col], "seconds"))
        values.append(_values(path, line, cells, columns, whats, len(axis)))
    if not times:
        raise _err(path, axis_line, "no data rows after the column header")
    t = np.array(times)
    v = np.array(values, dtype=np.float64).reshape(len(times), len(columns)) * scale
    series = []
    for i, label in enumerate(labels):
        subject = None
        if kind == "markers" and ":" in label:
            subject = label.split(":", 1)[0]
        series.append(Series(label, t, v[:, 3 * i:3 * i + 3], subject))
    what = "rigid bodies" if kind == "bodies" else "markers"
    start = settings.get("capture start time", (None, 0))[0] or None
    return Capture(str(path), "optitrack", kind, series, "y", rate_hz=rate,
                   first_frame=frames[0], first_time_s=times[0], start_text=start,
                   description=f"Motive CSV format {version}, {len(series)} {what}, "
                               f"{unit.lower()}")


# Format 1.1 (and the "Trackable Export Data" before it, Tracking Tools and early Motive) is
# row-oriented and describes itself in its comment rows: "frame" rows hold the frame index,
# the time (s), the count of rigid bodies tracked then and, per body, ID,x,y,z,qx,qy,qz,qw,yaw,
# pitch,roll, then the count of markers seen and, per marker, x,y,z,id[,name]; "rigidbody"
# (earlier "trackable") rows define the bodies (name, ID, marker count, marker offsets) and,
# with a frame index first, give per-frame details that are not needed here. Metres, Y up.
_MOTIVE_ROW_TYPES = ("comment", "info", "righthanded", "lefthanded", "rigidbody", "trackable",
                     "frame")


def _read_motive_rows(path: Path, rows, first) -> Capture:
    version = "1.0"
    names: dict[str, str] = {}
    times: list[float] = []
    frames: list[float] = []
    bodies: dict[str, dict[int, tuple[float, float, float]]] = {}
    markers: dict[str, dict[int, tuple[float, float, float]]] = {}
    marker_names: dict[str, str] = {}

    def num(line, cells, j, what):
        return _number(path, line, cells, j, what)

    for line, cells in _chain(first, rows):
        if _skippable(cells):
            continue
        kind = cells[0].lower()
        if kind == "lefthanded":
            raise _err(path, line, "a left-handed export: export it right-handed (Motive's "
                                   "default) so that the floor's orientation is known", 1)
        if kind == "info" and len(cells) > 2 and cells[1].lower() == "version":
            version = cells[2]
        elif kind in ("rigidbody", "trackable"):
            try:
                float(_cell(cells, 1))
            except ValueError:              # a definition: name, ID, marker count, offsets
                names[_cell(cells, 2)] = _cell(cells, 1)
        elif kind == "frame":
            k = len(times)
            frames.append(num(line, cells, 1, "Frame Index"))
            times.append(num(line, cells, 2, "Time Stamp"))
            n_bodies = int(num(line, cells, 3, "Rigid Body Count"))
            j = 4
            for _ in range(n_bodies):
                ident = _cell(cells, j)
                xyz = tuple(num(line, cells, j + i, f"{a} of rigid body {ident}")
                            for i, a in enumerate("XYZ", start=1))
                bodies.setdefault(ident, {})[k] = xyz
                j += 11
            n_markers = int(num(line, cells, j, "Marker Count"))
            width = (len(cells) - j - 1) // n_markers if n_markers else 4
            if n_markers and (width not in (4, 5) or len(cells) - j - 1 != width * n_markers):
                raise _err(path, line, f"expected {n_markers} markers of x,y,z,id[,name] after "
                                       f"the marker count, got {len(cells) - j - 1} cells",
                           j + 1, "Marker Count")
            for m in range(n_markers):
                base = j + 1 + m * width
                ident = _cell(cells, base + 3)
                markers.setdefault(ident, {})[k] = tuple(
                    num(line, cells, base + i, f"{a} of marker {ident}")
                    for i, a in enumerate("XYZ"))
                if width == 5 and _cell(cells, base + 4):
                    marker_names[ident] = _cell(cells, base + 4)
    if not times:
        raise TrackingFormatError(f"{path}: no 'frame' rows (an OptiTrack format {version} "
                                  "export lists one per frame)")
    t = np.array(times)
    kind = "bodies" if bodies else "markers"
    chosen = bodies or markers
    series = []
    for ident, seen in chosen.items():
        xyz = np.full((t.size, 3), np.nan)
        idx = np.fromiter(seen.keys(), dtype=np.int64)
        xyz[idx] = np.array(list(seen.values()), dtype=np.float64)
        if kind == "bodies":
            series.append(Series(names.get(ident, f"rigid body {ident}"), t, xyz))
        else:
            label = marker_names.get(ident, f"marker {ident}")
            subject = label.split(":", 1)[0] if ":" in label else None
            series.append(Series(label, t, xyz, subject))
    if not series:
        raise TrackingFormatError(f"{path}: no rigid body and no marker in any frame")
    rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 and np.median(np.diff(t)) > 0 \
        else None
    what = "rigid bodies" if kind == "bodies" else "markers"
    return Capture(str(path), "optitrack", kind, series, "y", rate_hz=rate,
                   first_frame=frames[0], first_time_s=times[0],
                   description=f"OptiTrack CSV format {version}, {len(series)} {what}, metres")


def _chain(first, rows):
    yield first
    yield from rows
