"""The scenario loader (towcable/params.py): every class of bad input is one line `file: key: reason`.

Each test edits a copy of the shipped paper scenario in a temporary folder and asserts that the
message names the file, the key and the reason and is a single line.  A hypothesis property test
makes random edits (random tables, keys and values of random types) and requires that the loader
either loads or raises ParamsError with a one-line message — never another exception.
"""
from __future__ import annotations

import builtins
import dataclasses
import datetime
import math
import shutil
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from towcable import params as P
from towcable.params import ParamsError, default_scenario_path, load_scenario, resolve_scenario

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "params"


def copy_params(dst: Path) -> Path:
    for sub in ("scenarios", "aircraft", "cable", "payload", "terrain"):
        shutil.copytree(SHIPPED / sub, dst / sub)
    return dst / "scenarios" / "paper.toml"


@pytest.fixture
def scn(tmp_path):
    return copy_params(tmp_path)


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} not once in {path}"
    path.write_text(text.replace(old, new))


def fails(path, *fragments) -> str:
    with pytest.raises(ParamsError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert "\n" not in msg and "\r" not in msg, msg
    for f in fragments:
        assert f in msg, f"{f!r} not in {msg!r}"
    return msg


def comp(scn: Path, name: str) -> Path:
    return {"aircraft": scn.parent.parent / "aircraft" / "table1.toml",
            "cable": scn.parent.parent / "cable" / "steel_2p5mm.toml",
            "payload": scn.parent.parent / "payload" / "table1_sphere.toml"}[name]


# ------------------------------------------------------------------------------ the valid scenario
def test_paper_scenario_loads_with_file_values():
    s = load_scenario(default_scenario_path())
    assert s.name == "paper"
    assert s.aircraft.mass_kg == 1200.0 and s.payload.mass_kg == 150.0           # Table 1
    assert s.cable.diameter_m == 0.0025 and s.initial.cable_length_m == 600.0   # Table 1
    assert s.initial.position_m == [-2000.0, -200.0, 500.0]                     # §4
    assert s.target.position_m == [-1000.0, 0.0, 1.5]                           # §4
    assert s.cable.mass_per_length_kgpm == pytest.approx(7850 * math.pi * 0.0025 ** 2 / 4)
    assert s.terrain_path.name == "paper_ridge.asc" and s.terrain_path.is_file()
    assert isinstance(s.planner.nodes, int)


def test_copy_loads(scn):
    assert load_scenario(scn).aircraft.mass_kg == 1200.0


# ------------------------------------------------------------------------------ resolve_scenario
@pytest.mark.parametrize("arg", ["paper", "paper.toml", "params/scenarios/paper.toml"])
@pytest.mark.parametrize("cwd", ["repo", "elsewhere"])
def test_resolve_scenario(arg, cwd, monkeypatch, tmp_path):
    monkeypatch.chdir(ROOT if cwd == "repo" else tmp_path)
    p = resolve_scenario(arg)
    assert p.resolve() == (SHIPPED / "scenarios" / "paper.toml").resolve()
    assert load_scenario(arg).name == "paper"


def test_resolve_scenario_none_and_unknown(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    assert resolve_scenario(None) == default_scenario_path()
    assert resolve_scenario("nope") == Path("nope")
    fails("nope", "nope", "file not found")
    fails("params/scenarios/nope.toml", "nope.toml", "file not found")


def test_an_existing_local_file_wins_over_a_shipped_name(tmp_path, monkeypatch):
    copy_params(tmp_path)
    monkeypatch.chdir(tmp_path / "scenarios")
    assert resolve_scenario("paper.toml") == Path("paper.toml")


# ------------------------------------------------------------------------------ unknown keys / tables
def test_unknown_key_in_component(scn):
    edit(comp(scn, "aircraft"), "mass_kg = 1200.0", "mass_kg = 1200.0\nmass_kgs = 3.0")
    fails(scn, "table1.toml", "aircraft.mass_kgs", "unknown key", "allowed:")


def test_unknown_key_in_scenario_section(scn):
    edit(scn, "[winch]", "[winch]\nreel_radius_m = 0.2")
    fails(scn, "paper.toml", "winch.reel_radius_m", "unknown key")


def test_unknown_key_in_scenario_table(scn):
    edit(scn, 'name = "paper"', 'name = "paper"\nweather = "sunny"')
    fails(scn, "paper.toml", "scenario.weather", "unknown key")


def test_unknown_table_in_scenario(scn):
    edit(scn, "[winch]", "[winchh]\nx = 1\n\n[winch]")
    fails(scn, "paper.toml", "winchh", "unknown table")


def test_unknown_table_in_component(scn):
    path = comp(scn, "cable")
    path.write_text(path.read_text() + "\n[payload]\nmass_kg = 1.0\n")
    fails(scn, "steel_2p5mm.toml", "payload", "unknown table")


def test_unprintable_key_stays_on_one_line(scn):
    edit(comp(scn, "payload"), "cd = 1.0", 'cd = 1.0\n"bad\\nkey" = 1')
    msg = fails(scn, "table1_sphere.toml", "payload.", "unknown key")
    assert "'bad\\nkey'" in msg


# ------------------------------------------------------------------------------ wrong types
@pytest.mark.parametrize("file,old,new,key,reason", [
    ("aircraft", "mass_kg = 1200.0", 'mass_kg = "1200"', "aircraft.mass_kg", "must be float (got str '1200')"),
    ("aircraft", "cd0 = 0.015", "cd0 = true", "aircraft.cd0", "must be float (got bool True)"),
    ("scenario", "nodes = 40", "nodes = 40.0", "planner.nodes", "must be int (got float 40.0)"),
    ("scenario", "position_m = [-1000.0, 0.0, 1.5]", 'position_m = [-1000.0, "0", 1.5]',
     "target.position_m", "every element must be a finite number"),
    ("scenario", "speed_mps = 50.0", "speed_mps = [50.0]", "initial.speed_mps", "must be float (got list"),
    ("scenario", "speed_mps = 50.0", "speed_mps = nan", "initial.speed_mps", "must be finite"),
    ("scenario", 'model = "isa"', "model = 1", "atmosphere.model", "must be str (got int 1)"),
    ("cable", 'name = "steel_2p5mm"', "name = 2025-01-01", "cable.name", "must be str (got date"),
    ("scenario", 'aircraft = "../aircraft/table1.toml"', "aircraft = 3", "scenario.aircraft", "must be str"),
    ("scenario", 'terrain = "../terrain/paper_ridge.asc"', "terrain = false", "scenario.terrain", "must be str"),
])
def test_wrong_type(scn, file, old, new, key, reason):
    path = scn if file == "scenario" else comp(scn, file)
    edit(path, old, new)
    fails(scn, path.name, key, reason)


def test_table_given_as_value(scn):
    text = scn.read_text()
    text = text[:text.index("[winch]")] + text[text.index("[planner]"):]
    scn.write_text("winch = 5\n" + text)  # a top-level key "winch" that is not a table
    fails(scn, "paper.toml", "winch", "must be a table [winch] (got int)")


# ------------------------------------------------------------------------------ missing values / tables
def test_missing_value(scn):
    edit(comp(scn, "aircraft"), "mass_kg = 1200.0", "")
    fails(scn, "table1.toml", "aircraft.mass_kg", "missing", "aircraft mass")


def test_missing_value_in_scenario(scn):
    edit(scn, "speed_mps = 50.0", "")
    fails(scn, "paper.toml", "initial.speed_mps", "missing")


def test_key_without_value_is_malformed_toml(scn):
    edit(comp(scn, "aircraft"), "mass_kg = 1200.0", "mass_kg =")
    fails(scn, "table1.toml", "not valid TOML", "line 4")


def test_missing_component_path(scn):
    edit(scn, 'cable = "../cable/steel_2p5mm.toml"', "")
    fails(scn, "paper.toml", "scenario.cable", "missing")


def test_missing_section(scn):
    text = scn.read_text()
    start = text.index("[winch]")
    end = text.index("[planner]")
    scn.write_text(text[:start] + text[end:])
    fails(scn, "paper.toml", "winch", "missing table [winch]")


def test_missing_scenario_table(scn):
    text = scn.read_text()
    scn.write_text(text[:text.index("[scenario]")] + text[text.index("[atmosphere]"):])
    fails(scn, "paper.toml", "scenario", "missing table [scenario]")


def test_missing_component_table(scn):
    comp(scn, "payload").write_text("# nothing here\n")
    fails(scn, "table1_sphere.toml", "payload", "missing table [payload]")


def test_optional_section_defaults(scn):
    text = scn.read_text()
    scn.write_text(text[:text.index("[sim]")])
    s = load_scenario(scn)
    assert s.sim == P.SimSettings()


def test_companion_section_defaults_and_file_values(scn):
    """The flight's settings: every key has a default; values in [companion] are read and checked."""
    assert load_scenario(scn).companion == P.Companion()
    scn.write_text(scn.read_text() + "\n[companion]\nwinch_gain = 0.8\nwarm_max_iter = 25\nadapt_pitch_limits = false\n")
    c = load_scenario(scn).companion
    assert (c.winch_gain, c.warm_max_iter, c.adapt_pitch_limits) == (0.8, 25, False)
    assert dataclasses.replace(c, winch_gain=0.5, warm_max_iter=30, adapt_pitch_limits=True) == P.Companion()
    for f in dataclasses.fields(P.Companion):        # every field documents itself with a unit or a range
        assert f.metadata.get("doc"), f.name


@pytest.mark.parametrize("line,key,reason", [
    ("winch_gain = -0.5", "companion.winch_gain", "must be >= 0 (got -0.5)"),
    ("replan_period_s = 0.0", "companion.replan_period_s", "must be > 0"),
    ("warm_max_iter = 2.5", "companion.warm_max_iter", "must be int (got float 2.5)"),
    ("exit_eta = 1.5", "companion.exit_eta", "must be in [0, 1]"),
    ("adapt_pitch_limits = 1", "companion.adapt_pitch_limits", "must be bool (got int 1)"),
    ("slow_bias = true", "companion.slow_bias", "unknown key"),
    ("replan_solver = \"rti\"", "companion.replan_solver", "must be one of 'ipopt-coarse', 'ipopt' (got 'rti')"),
    ("replan_nodes = 2", "companion.replan_nodes", "must be in [4, 2000] (got 2)"),
    ("cable_observer = \"kalman\"", "companion.cable_observer", "must be one of 'shadow', 'ekf' (got 'kalman')"),
    ("cable_ekf_tip_std_m = 0", "companion.cable_ekf_tip_std_m", "must be > 0"),
    ("replan_nodes = 20.5", "companion.replan_nodes", "must be int (got float 20.5)"),
])
def test_companion_section_errors_are_one_line(scn, line, key, reason):
    scn.write_text(scn.read_text() + f"\n[companion]\n{line}\n")
    fails(scn, "paper.toml", key, reason)


# ------------------------------------------------------------------------------ impossible values
@pytest.mark.parametrize("file,old,new,key,reason", [
    ("aircraft", "mass_kg = 1200.0", "mass_kg = -1200.0", "aircraft.mass_kg", "must be > 0 (got -1200.0)"),
    ("payload", "mass_kg = 150.0", "mass_kg = 0", "payload.mass_kg", "must be > 0"),
    ("cable", "diameter_m = 0.0025", "diameter_m = 0.0", "cable.diameter_m", "must be > 0 (got 0.0)"),
    ("aircraft", "eta_max = 1.0", "eta_max = 0.0", "aircraft.eta_max", "must be > eta_min"),
    ("aircraft", "eta_max = 1.0", "eta_max = 1.5", "aircraft.eta_max", "must be in [0, 1]"),
    ("aircraft", "speed_max_mps = 75.0", "speed_max_mps = 30.0", "aircraft.speed_max_mps", "must be > speed_min_mps"),
    ("scenario", "speed_mps = 50.0", "speed_mps = 90.0", "initial.speed_mps", "outside the aircraft's [36.0, 75.0]"),
    ("scenario", "speed_mps = 50.0", "speed_mps = 20.0", "initial.speed_mps", "outside the aircraft's"),
    ("scenario", "link_lengths_m = [300.0, 300.0]", "link_lengths_m = [300.0, -1.0]", "initial.link_lengths_m",
     "every element must be > 0"),
    ("scenario", "link_lengths_m = [300.0, 300.0]", "link_lengths_m = []", "initial.link_lengths_m",
     "at least one element"),
    ("scenario", "position_m = [-2000.0, -200.0, 500.0]", "position_m = [-2000.0, 500.0]", "initial.position_m",
     "must have 3 elements"),
    ("scenario", 'model = "isa"', 'model = "standard"', "atmosphere.model", "must be one of 'isa', 'vacuum'"),
    ("scenario", "tf_max_s = 60.0", "tf_max_s = 5.0", "planner.tf_max_s", "must be > tf_min_s"),
    ("scenario", "length_max_m = 700.0", "length_max_m = 200.0", "initial.link_lengths_m", "outside the winch"),
    ("scenario", "position_m = [-2000.0, -200.0, 500.0]", "position_m = [-2000.0, -200.0, -5.0]",
     "initial.position_m", "altitude z must be > 0"),
])
def test_impossible_value(scn, file, old, new, key, reason):
    path = scn if file == "scenario" else comp(scn, file)
    edit(path, old, new)
    fails(scn, path.name, key, reason)


def test_huge_integer_for_float(scn):
    edit(comp(scn, "aircraft"), "mass_kg = 1200.0", "mass_kg = 9223372036854775807")
    assert load_scenario(scn).aircraft.mass_kg == pytest.approx(9.223372036854776e18)


@pytest.mark.parametrize("pos,key", [("[5000.0, 0.0, 1.5]", "target.position_m"),
                                     ("[-1000.0, -1300.0, 1.5]", "target.position_m")])
def test_target_outside_terrain(scn, pos, key):
    edit(scn, "position_m = [-1000.0, 0.0, 1.5]", f"position_m = {pos}")
    fails(scn, "paper.toml", key, "outside the terrain grid", "paper_ridge.asc")


def test_start_outside_terrain(scn):
    edit(scn, "position_m = [-2000.0, -200.0, 500.0]", "position_m = [-2000.0, 9000.0, 500.0]")
    fails(scn, "paper.toml", "initial.position_m", "outside the terrain grid")


# ------------------------------------------------------------------------------ files
def test_missing_scenario_file(tmp_path):
    fails(tmp_path / "none.toml", "none.toml", "file not found")


@pytest.mark.parametrize("key,old", [("aircraft", "../aircraft/table1.toml"), ("cable", "../cable/steel_2p5mm.toml"),
                                     ("terrain", "../terrain/paper_ridge.asc")])
def test_missing_component_file(scn, key, old):
    edit(scn, f'"{old}"', '"../nowhere/missing.file"')
    fails(scn, "paper.toml", f"scenario.{key}", "file not found", "missing.file")


def test_component_path_is_a_directory(scn):
    edit(scn, '"../aircraft/table1.toml"', '"../aircraft"')
    fails(scn, "aircraft", "is a directory")


def test_component_path_with_nul_byte(scn):
    edit(scn, '"../aircraft/table1.toml"', '"../aircraft/\\u0000.toml"')
    fails(scn, "paper.toml", "scenario.aircraft", "not a usable file path")


def test_unreadable_file(scn, monkeypatch):
    target = comp(scn, "cable").resolve()
    real_open = builtins.open

    def fake_open(file, *a, **k):  # tests run as root: chmod 000 would not stop the read
        if Path(file).resolve() == target:
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *a, **k)

    monkeypatch.setattr(builtins, "open", fake_open)
    fails(scn, "steel_2p5mm.toml", "cannot read", "Permission denied")


def test_binary_file(scn):
    comp(scn, "payload").write_bytes(b"\xff\xfe\x00garbage\x80")
    fails(scn, "table1_sphere.toml", "not valid TOML")


@pytest.mark.parametrize("bad", ["mass_kg = = 3", "[aircraft", "mass_kg = 1200.0\nmass_kg = 3.0", "x = 'unterminated"])
def test_malformed_toml(scn, bad):
    edit(comp(scn, "aircraft"), "mass_kg = 1200.0", bad)
    fails(scn, "table1.toml", "not valid TOML", "line")


def test_malformed_terrain_header_via_scenario(scn):
    asc = scn.parent.parent / "terrain" / "paper_ridge.asc"
    edit(asc, "cellsize 25.000000\n", "")
    fails(scn, "paper_ridge.asc", "cellsize", "missing")


def test_malformed_terrain_rows_via_scenario(scn):
    asc = scn.parent.parent / "terrain" / "paper_ridge.asc"
    lines = asc.read_text().splitlines()
    lines[20] = lines[20].replace(" ", " -9999 ", 1).rsplit(" ", 1)[0]   # one NODATA cell, same count
    asc.write_text("\n".join(lines) + "\n")
    fails(scn, "paper_ridge.asc", "heights", "NODATA", "row 15")
    asc.write_text("\n".join(lines[:-1]) + "\n")
    fails(scn, "paper_ridge.asc", "heights", "136 rows, expected nrows = 137")


# ------------------------------------------------------------------------------ fields added by others
def test_coerce_knows_bool_and_typed_lists():
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Extra:
        flag: bool = P.p("a switch", default=False)
        gains: list[float] = P.p("gains", default=[1.0])
        names: list[str] = P.p("names", default=["a"])
        count: int = P.p("count", default=1)

    e = P._build(Extra, {"flag": True, "gains": [1, 2.5], "names": ["x", "y"], "count": 3}, "f.toml", "extra")
    assert e == Extra(True, [1.0, 2.5], ["x", "y"], 3)
    for table, reason in [({"flag": 1}, "extra.flag: must be bool (got int 1)"),
                          ({"gains": [1, "a"]}, "extra.gains: every element must be a finite number"),
                          ({"names": ["a", 2]}, "extra.names: every element must be str"),
                          ({"count": True}, "extra.count: must be int (got bool True)")]:
        with pytest.raises(ParamsError, match=None) as exc:
            P._build(Extra, table, "f.toml", "extra")
        assert str(exc.value) == f"f.toml: {reason}" or str(exc.value).startswith(f"f.toml: {reason}")


# ------------------------------------------------------------------------------ random edits (hypothesis)
def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (datetime.date, datetime.datetime)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_toml_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_str(k)} = {_toml_val(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_dumps(doc: dict) -> str:
    lines = [f"{_toml_str(k)} = {_toml_val(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{_toml_str(k)}]")
            lines += [f"{_toml_str(kk)} = {_toml_val(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


_text = st.text(alphabet=st.one_of(st.characters(exclude_categories=("Cs",)), st.sampled_from("\n\r\t \"'\\.=[]#_-aZ09")), max_size=10)
_scalars = st.one_of(
    st.integers(min_value=-(2 ** 63), max_value=2 ** 63 - 1),
    st.sampled_from([0, 1, -1, 2, 40, 0.0, -0.0, 1.0, -1.0, 0.5, 36.0, 75.0, 50.0, 1e-300, 1e308, 300.0, 700.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-3000, max_value=3000),
    st.booleans(),
    _text,
    st.sampled_from(["isa", "vacuum", "ipopt", "fatrop", "../aircraft/table1.toml", "../terrain/paper_ridge.asc",
                     "", ".", "..", "/", "../cable", "../scenarios/paper.toml"]),
    st.dates(),
)
_values = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(_text, inner, max_size=3)),
                       max_leaves=6)


def _load_docs(scn: Path) -> dict:
    return {"scenario": tomllib.loads(scn.read_text()),
            **{c: tomllib.loads(comp(scn, c).read_text()) for c in ("aircraft", "cable", "payload")}}


@st.composite
def _edit(draw, docs):
    which = draw(st.sampled_from(sorted(docs)))
    doc = docs[which]
    table = draw(st.one_of(st.sampled_from(sorted(doc)), _text))
    op = draw(st.sampled_from(["set", "set", "set", "delete_key", "delete_table", "replace_table"]))
    keys = sorted(doc.get(table, {})) if isinstance(doc.get(table), dict) else []
    key = draw(st.one_of(st.sampled_from(keys), _text) if keys else _text)
    value = draw(_values)
    return which, table, op, key, value


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    scn = copy_params(d)
    return scn, _load_docs(scn)


def _apply(docs, edits):
    import copy
    docs = copy.deepcopy(docs)
    for which, table, op, key, value in edits:
        doc = docs[which]
        if op == "delete_table":
            doc.pop(table, None)
        elif op == "replace_table":
            doc[table] = value
        else:
            t = doc.setdefault(table, {})
            if not isinstance(t, dict):
                doc[table] = t = {}
            if op == "delete_key":
                t.pop(key, None)
            else:
                t[key] = value
    return docs


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_edits_load_or_fail_in_one_line(fuzz_dir, data):
    scn, docs = fuzz_dir
    edits = data.draw(st.lists(_edit(docs), min_size=1, max_size=3))
    new = _apply(docs, edits)
    paths = {"scenario": scn, **{c: comp(scn, c) for c in ("aircraft", "cable", "payload")}}
    for which, doc in new.items():
        text = toml_dumps(doc)
        tomllib.loads(text)  # the edit itself is valid TOML (else the test would only probe the parser)
        paths[which].write_text(text)
    try:
        s = load_scenario(scn)
    except ParamsError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "\r" not in msg, msg
        assert ": " in msg
    else:
        assert isinstance(s, P.Scenario)
        assert s.aircraft.eta_max > s.aircraft.eta_min
        assert s.aircraft.speed_min_mps <= s.initial.speed_mps <= s.aircraft.speed_max_mps
    finally:
        for which, doc in docs.items():
            paths[which].write_text(toml_dumps(doc))
