"""ESRI ASCII terrain I/O (towcable/terrain_io.py): round trip, orientation, cell centres, and a
one-line `file: key: reason` error for each kind of malformed grid."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from towcable.errors import ParamsError
from towcable.terrain_io import read_asc, read_asc_extent, write_asc

ROOT = Path(__file__).resolve().parent.parent


def asc_text(header: dict, rows) -> str:
    head = "".join(f"{k} {v}\n" for k, v in header.items())
    return head + "".join(" ".join(str(v) for v in r) + "\n" for r in rows)


GOOD_HDR = {"ncols": 5, "nrows": 4, "xllcenter": 100.0, "yllcenter": -50.0, "cellsize": 10.0, "NODATA_value": -9999}
GOOD_ROWS = [[1, 2, 3, 4, 5], [6, 7, 8, 9, 10], [11, 12, 13, 14, 15], [16, 17, 18, 19, 20]]  # north row first


def write(tmp_path, text, name="t.asc") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def fails(path, *fragments, extent=False):
    with pytest.raises(ParamsError) as exc:
        (read_asc_extent if extent else read_asc)(path)
    msg = str(exc.value)
    assert "\n" not in msg and "\r" not in msg, msg
    assert Path(path).name in msg
    for f in fragments:
        assert f in msg, f"{f!r} not in {msg!r}"
    return msg


# ------------------------------------------------------------------------------ good grids
def test_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    x = -3200.0 + 25.0 * np.arange(9)     # North
    y = -1200.0 + 25.0 * np.arange(6)     # East
    h = rng.uniform(-50, 300, (9, 6))
    p = tmp_path / "rt.asc"
    write_asc(p, x, y, h, fmt="%.6f")
    g = read_asc(p)
    assert np.array_equal(g.x_m, x) and np.array_equal(g.y_m, y)
    assert np.max(np.abs(g.h_m - h)) <= 5e-7
    assert read_asc_extent(p) == ((x[0], x[-1]), (y[0], y[-1]))
    assert g.path == p


def test_orientation_north_row_first(tmp_path):
    """File rows run north to south, columns west to east; h_m[i, j] is at (x_m[i] N, y_m[j] E)."""
    g = read_asc(write(tmp_path, asc_text(GOOD_HDR, GOOD_ROWS)))
    assert g.x_m.tolist() == [-50.0, -40.0, -30.0, -20.0]       # yllcenter: northings (paper x)
    assert g.y_m.tolist() == [100.0, 110.0, 120.0, 130.0, 140.0]  # xllcenter: eastings (paper y)
    assert g.h_m[-1, 0] == 1 and g.h_m[-1, -1] == 5            # northernmost row, west to east
    assert g.h_m[0, 0] == 16                                   # south-west corner


def test_xllcorner_reads_cell_centres(tmp_path):
    hdr = dict(GOOD_HDR)
    del hdr["xllcenter"], hdr["yllcenter"]
    hdr.update(xllcorner=95.0, yllcorner=-55.0)
    g_corner = read_asc(write(tmp_path, asc_text(hdr, GOOD_ROWS), "corner.asc"))
    g_center = read_asc(write(tmp_path, asc_text(GOOD_HDR, GOOD_ROWS), "center.asc"))
    assert g_corner.x_m[0] == -50.0 and g_corner.y_m[0] == 100.0   # corner + cellsize / 2
    assert np.array_equal(g_corner.x_m, g_center.x_m) and np.array_equal(g_corner.y_m, g_center.y_m)
    assert np.array_equal(g_corner.h_m, g_center.h_m)


def test_header_case_and_blank_lines(tmp_path):
    text = asc_text({k.upper(): v for k, v in GOOD_HDR.items()}, GOOD_ROWS).replace("CELLSIZE", "\nCellSize")
    assert read_asc(write(tmp_path, text)).h_m.shape == (4, 5)


def test_shipped_terrain_header_matches_generator():
    g = read_asc(ROOT / "params" / "terrain" / "paper_ridge.asc")
    assert g.x_m[0] == -3200.0 and g.x_m[-1] == 200.0 and g.y_m[0] == -1200.0 and g.y_m[-1] == 1200.0
    assert np.all(np.diff(g.x_m) == 25.0)


def test_write_rejects_non_uniform(tmp_path):
    with pytest.raises(ValueError):
        write_asc(tmp_path / "x.asc", [0, 1, 3], [0, 1, 2], np.zeros((3, 3)))
    with pytest.raises(ValueError):
        write_asc(tmp_path / "x.asc", [0, 1, 2], [0, 1, 2], np.zeros((2, 3)))


# ------------------------------------------------------------------------------ malformed grids
@pytest.mark.parametrize("key", ["ncols", "nrows", "cellsize"])
def test_missing_header_key(tmp_path, key):
    hdr = {k: v for k, v in GOOD_HDR.items() if k != key}
    fails(write(tmp_path, asc_text(hdr, GOOD_ROWS)), key, "missing")


@pytest.mark.parametrize("axis", ["x", "y"])
def test_missing_origin(tmp_path, axis):
    hdr = {k: v for k, v in GOOD_HDR.items() if k != f"{axis}llcenter"}
    fails(write(tmp_path, asc_text(hdr, GOOD_ROWS)), f"{axis}llcenter", "missing")
    fails(write(tmp_path, asc_text(hdr, GOOD_ROWS)), f"{axis}llcenter", "missing", extent=True)


@pytest.mark.parametrize("key,val,reason", [
    ("ncols", "five", "not a number"), ("cellsize", "-1", "must be > 0"), ("cellsize", "nan", "must be finite"),
    ("ncols", "4.5", "must be a whole number"), ("nrows", "2", "at least 4 x 4"),
    ("xllcenter", "inf", "must be finite"),
    ("nrows", "3315432971", "at most 100000 points a side"),
])
def test_bad_header_value(tmp_path, key, val, reason):
    hdr = dict(GOOD_HDR, **{key: val})
    fails(write(tmp_path, asc_text(hdr, GOOD_ROWS)), key, reason)


def test_unknown_and_duplicate_header_keys(tmp_path):
    fails(write(tmp_path, asc_text(dict(GOOD_HDR, zscale=1), GOOD_ROWS)), "zscale", "unknown header key")
    text = asc_text(GOOD_HDR, GOOD_ROWS).replace("cellsize 10.0\n", "cellsize 10.0\ncellsize 20.0\n")
    fails(write(tmp_path, text), "cellsize", "given twice")
    fails(write(tmp_path, asc_text(dict(GOOD_HDR, xllcorner=95.0), GOOD_ROWS)), "xllcorner", "not both")
    fails(write(tmp_path, asc_text(GOOD_HDR, GOOD_ROWS).replace("cellsize 10.0", "cellsize 10.0 m")),
          "cellsize", "'key value'")


@pytest.mark.parametrize("rows,reason", [
    (GOOD_ROWS[:3], "3 rows, expected nrows = 4"),
    (GOOD_ROWS + [[1, 2, 3, 4, 5]], "more than nrows = 4 rows"),
    (GOOD_ROWS[:2] + [[1, 2, 3, 4]] + GOOD_ROWS[3:], "row 3 (line 9) has 4 values, expected ncols = 5"),
    (GOOD_ROWS[:1] + [[1, 2, "x7", 4, 5]] + GOOD_ROWS[2:], "row 2 (line 8): 'x7' is not a number"),
    (GOOD_ROWS[:1] + [[1, 2, -9999, 4, -9999]] + GOOD_ROWS[2:], "2 NODATA cell(s) (first at row 2, column 3)"),
    (GOOD_ROWS[:3] + [[1, 2, 3, "nan", 5]], "non-finite value at row 4, column 4"),
    ([], "no height rows"),
])
def test_bad_rows(tmp_path, rows, reason):
    fails(write(tmp_path, asc_text(GOOD_HDR, rows)), "heights", reason)


def test_unreadable_files(tmp_path):
    fails(tmp_path / "absent.asc", "cannot read terrain")
    fails(tmp_path / "absent.asc", "cannot read terrain", extent=True)
    (tmp_path / "dir.asc").mkdir()
    fails(tmp_path / "dir.asc", "cannot read terrain")
    p = tmp_path / "bin.asc"
    p.write_bytes(b"\xff\xfe\x00\x81 binary")
    fails(p, "not a text")
    fails(p, "not a text", extent=True)


# ------------------------------------------------------------------------------ random damage (hypothesis)
_tok = st.one_of(st.sampled_from(["ncols", "nrows", "xllcorner", "yllcenter", "cellsize", "NODATA_value", "-9999",
                                  "nan", "inf", "1e400", "0", "-1", "4", "5", "10", "", " ", "\t", "x", "1,5"]),
                 st.text(alphabet=st.characters(exclude_categories=("Cs",)), max_size=6),
                 st.floats().map(repr), st.integers(-10, 10).map(str))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_damage_reads_or_fails_in_one_line(tmp_path, data):
    lines = asc_text(GOOD_HDR, GOOD_ROWS).splitlines()
    for _ in range(data.draw(st.integers(1, 3))):
        k = data.draw(st.integers(0, len(lines) - 1))
        op = data.draw(st.sampled_from(["replace_token", "delete_line", "duplicate_line", "insert_line"]))
        if op == "replace_token":
            toks = lines[k].split() or [""]
            toks[data.draw(st.integers(0, len(toks) - 1))] = data.draw(_tok)
            lines[k] = " ".join(toks)
        elif op == "delete_line" and len(lines) > 1:
            del lines[k]
        elif op == "duplicate_line":
            lines.insert(k, lines[k])
        else:
            lines.insert(k, " ".join(data.draw(st.lists(_tok, max_size=3))))
    p = tmp_path / "fuzz.asc"
    p.write_text("\n".join(lines) + "\n")
    for reader in (read_asc, read_asc_extent):
        try:
            reader(p)
        except ParamsError as exc:
            assert "\n" not in str(exc) and "\r" not in str(exc), str(exc)
            assert str(exc).startswith(str(p)) or str(exc).startswith(repr(str(p)))
