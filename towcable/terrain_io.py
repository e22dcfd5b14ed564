"""ESRI ASCII grid (``.asc``) terrain files: read and write.

Header keys (case-insensitive): ``ncols``, ``nrows``, ``xllcenter``/``xllcorner``,
``yllcenter``/``yllcorner``, ``cellsize``, optional ``nodata_value``; then ``nrows`` rows of
``ncols`` heights [m], the northernmost row first.  The file's x is easting and y northing, so in
the paper frame (see :mod:`towcable.frames`) the grid is returned as

    x_m  (nrows,)  northings of the rows, ascending        (paper x, North)
    y_m  (ncols,)  eastings of the columns, ascending      (paper y, East)
    h_m  (nrows, ncols)  terrain height above the local z = 0 at (x_m[i], y_m[j]) [m]

With ``*llcorner`` the heights are taken at the cell centres (corner + cellsize/2).  NODATA cells
are an error: a terrain with holes cannot be flown over safely.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ParamsError

_REQUIRED = ("ncols", "nrows", "cellsize")
_MAX_SIDE = 100_000  # points per side: larger headers are typos (and would not fit in memory)
_KNOWN = ("ncols", "nrows", "xllcenter", "xllcorner", "yllcenter", "yllcorner", "cellsize", "nodata_value")


@dataclass(frozen=True)
class TerrainGrid:
    x_m: np.ndarray
    y_m: np.ndarray
    h_m: np.ndarray
    path: Path | None = None


def _header(path: Path, lines):
    hdr = {}
    for k, line in enumerate(lines):
        parts = line.split()
        if not parts:
            continue
        key = parts[0].lower()
        if _is_number(key):  # the first row of heights
            return hdr, k
        if key not in _KNOWN:
            raise ParamsError(f"{path}: line {k + 1}: {_short(parts[0])}: unknown header key "
                              f"(ESRI ASCII: {', '.join(_KNOWN)})")
        if len(parts) != 2:
            raise ParamsError(f"{path}: line {k + 1}: {key}: header line must be 'key value'")
        if key in hdr:
            raise ParamsError(f"{path}: line {k + 1}: {key}: given twice in the header")
        try:
            hdr[key] = float(parts[1])
        except ValueError:
            raise ParamsError(f"{path}: {key}: not a number ({_short(parts[1])})") from None
        if not np.isfinite(hdr[key]):
            raise ParamsError(f"{path}: {key}: must be finite (got {parts[1]})")
    raise ParamsError(f"{path}: heights: no height rows after the header")


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _short(tok: str) -> str:
    return repr(tok if len(tok) <= 40 else tok[:37] + "...")


def _lower_left_centre(path, hdr, ax, cs):
    """The lower-left cell centre along ``ax`` ("x" easting, "y" northing) [m]: {ax}llcenter, or
    {ax}llcorner + half a cell."""
    if f"{ax}llcenter" in hdr:
        return hdr[f"{ax}llcenter"]
    if f"{ax}llcorner" in hdr:
        return hdr[f"{ax}llcorner"] + cs / 2
    raise ParamsError(f"{path}: {ax}llcenter: missing (or {ax}llcorner)")


def _grid_axes(path, hdr):
    for key in _REQUIRED:
        if key not in hdr:
            raise ParamsError(f"{path}: {key}: missing from the ESRI ASCII header")
    for key in ("ncols", "nrows"):
        if not float(hdr[key]).is_integer():
            raise ParamsError(f"{path}: {key}: must be a whole number (got {hdr[key]:g})")
    ncols, nrows, cs = int(hdr["ncols"]), int(hdr["nrows"]), hdr["cellsize"]
    if ncols > _MAX_SIDE or nrows > _MAX_SIDE:
        raise ParamsError(f"{path}: ncols/nrows: at most {_MAX_SIDE} points a side (got {nrows} x {ncols})")
    if ncols < 4 or nrows < 4:
        raise ParamsError(f"{path}: ncols/nrows: a terrain needs at least 4 x 4 points (got {nrows} x {ncols})")
    if not cs > 0:
        raise ParamsError(f"{path}: cellsize: must be > 0 (got {cs})")
    for ax in ("x", "y"):
        if f"{ax}llcenter" in hdr and f"{ax}llcorner" in hdr:
            raise ParamsError(f"{path}: {ax}llcorner: give either {ax}llcenter or {ax}llcorner, not both")
    e0, n0 = _lower_left_centre(path, hdr, "x", cs), _lower_left_centre(path, hdr, "y", cs)
    x = n0 + cs * np.arange(nrows)  # northings (paper x)
    y = e0 + cs * np.arange(ncols)  # eastings (paper y)
    return x, y


def _read_lines(path, read):
    """``read()`` (the lines of the grid file ``path``) with its failures as one-line ParamsErrors."""
    try:
        return read()
    except OSError as exc:
        raise ParamsError(f"{path}: cannot read terrain: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ParamsError(f"{path}: not a text (ESRI ASCII) grid") from None
    except ValueError as exc:  # e.g. a NUL byte in the path
        raise ParamsError(f"{path!r}: cannot read terrain: {exc}") from None


def read_asc_extent(path) -> tuple[tuple[float, float], tuple[float, float]]:
    """((xmin, xmax), (ymin, ymax)) of a grid in the paper frame, from its header only."""
    path = Path(path)

    def head_lines():
        with open(path) as fh:
            return [fh.readline() for _ in range(32)]  # header (<= 8 keys, maybe blank lines) + a row
    head = _read_lines(path, head_lines)
    hdr, _ = _header(path, head)
    x, y = _grid_axes(path, hdr)
    return (float(x[0]), float(x[-1])), (float(y[0]), float(y[-1]))


def read_asc(path) -> TerrainGrid:
    path = Path(path)
    lines = _read_lines(path, lambda: path.read_text().splitlines())
    hdr, start = _header(path, lines)
    x, y = _grid_axes(path, hdr)
    rows = []
    for k in range(start, len(lines)):
        toks = lines[k].split()
        if not toks:
            continue
        row = len(rows) + 1
        if row > len(x):
            raise ParamsError(f"{path}: heights: more than nrows = {len(x)} rows (line {k + 1})")
        if len(toks) != len(y):
            raise ParamsError(f"{path}: heights: row {row} (line {k + 1}) has {len(toks)} values, "
                              f"expected ncols = {len(y)}")
        try:
            rows.append([float(v) for v in toks])
        except ValueError:
            bad = next(v for v in toks if not _is_number(v))
            raise ParamsError(f"{path}: heights: row {row} (line {k + 1}): {_short(bad)} is not a number") from None
    if len(rows) != len(x):
        raise ParamsError(f"{path}: heights: {len(rows)} rows, expected nrows = {len(x)}")
    h = np.array(rows[::-1])  # file: north row first -> ascending x
    if "nodata_value" in hdr and np.any(h == hdr["nodata_value"]):
        n = int(np.sum(h == hdr["nodata_value"]))
        i, j = np.argwhere(h[::-1] == hdr["nodata_value"])[0]
        raise ParamsError(f"{path}: heights: {n} NODATA cell(s) (first at row {i + 1}, column {j + 1}); "
                          f"fill them before flying")
    if not np.all(np.isfinite(h)):
        i, j = np.argwhere(~np.isfinite(h[::-1]))[0]
        raise ParamsError(f"{path}: heights: non-finite value at row {i + 1}, column {j + 1}")
    return TerrainGrid(x_m=x, y_m=y, h_m=h, path=path)


def write_asc(path, x_m, y_m, h_m, fmt="%.3f") -> None:
    """Write heights h_m[i, j] at (x_m[i] North, y_m[j] East) on a uniform grid."""
    x_m, y_m, h_m = np.asarray(x_m, float), np.asarray(y_m, float), np.asarray(h_m, float)
    if h_m.shape != (len(x_m), len(y_m)) or len(x_m) < 2 or len(y_m) < 2:
        raise ValueError(f"h_m has shape {h_m.shape}, expected ({len(x_m)}, {len(y_m)}) with >= 2 points each")
    cs = x_m[1] - x_m[0]
    if not cs > 0:
        raise ValueError("x_m and y_m must be ascending")
    if not (np.allclose(np.diff(x_m), cs) and np.allclose(np.diff(y_m), cs)):
        raise ValueError("ESRI ASCII grids need one uniform cell size on both axes")
    with open(path, "w") as fh:
        fh.write(f"ncols {len(y_m)}\nnrows {len(x_m)}\nxllcenter {y_m[0]:.6f}\nyllcenter {x_m[0]:.6f}\n"
                 f"cellsize {cs:.6f}\nNODATA_value -9999\n")
        for row in h_m[::-1]:
            fh.write(" ".join(fmt % v for v in row) + "\n")
