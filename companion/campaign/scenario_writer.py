"""One run's dispersed scenario, as files: ``scenario.toml`` + ``aircraft.toml``, ``cable.toml``,
``payload.toml`` and a copy of the terrain grid ``terrain.asc``, all in the run's folder
``DIR/runs/NNNN/`` so the folder is a self-contained scenario (``towcable fly DIR/runs/0007/scenario.toml``
flies run 7 again; it also travels as text to a Dask worker on another machine).

The base scenario's own TOML tables are copied and only the dispersed keys change (keys the base
file leaves at their default are written explicitly when dispersed).  ``how``: ``set`` replaces the
value, ``add`` adds the draw to the base value, ``scale`` multiplies the base value by it.  The
derived wind keys (towcable/params.py frame: x North, y East, z up)::

    wind.velocity_mps = [-V cos(chi_from), -V sin(chi_from), w_up]

with V = ``wind.speed_mps`` and chi_from = ``wind.from_deg`` (base values from the base velocity
when only one of them is dispersed).

The TOML writer here handles what these files hold: tables of strings, booleans, integers,
finite floats and flat lists of those (every float is written with ``repr`` so it reads back
bit-identical).
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import re
from pathlib import Path

from towcable import params as P
from towcable.params import ParamsError

from .spec import COMPONENT_SECTIONS, CampaignSpec

__all__ = ["render_run", "write_files", "dumps_toml", "inputs_digest", "wind_from_velocity"]

_BARE = re.compile(r"[A-Za-z0-9_-]+")


# ------------------------------------------------------------------------------------- TOML writer
def _toml_key(k: str) -> str:
    return k if _BARE.fullmatch(k) else _toml_str(k)


def _toml_str(s: str) -> str:
    out = json.dumps(s, ensure_ascii=False)          # JSON escapes are TOML basic-string escapes
    return out.replace("\x7f", "\\u007f")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"not a finite number: {v!r}")
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(doc: dict, header: str = "") -> str:
    """TOML text of ``{table: {key: value}}`` (plus top-level scalars), tables in dict order."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    scalars = {k: v for k, v in doc.items() if not isinstance(v, dict)}
    for k, v in scalars.items():
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")

    def table(prefix, t):
        lines.append("")
        lines.append(f"[{prefix}]")
        subs = {}
        for k, v in t.items():
            if isinstance(v, dict):
                subs[k] = v
            else:
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in subs.items():
            table(f"{prefix}.{_toml_key(k)}", v)

    for k, v in doc.items():
        if isinstance(v, dict):
            table(_toml_key(k), v)
    return "\n".join(lines).lstrip("\n") + "\n"


# ------------------------------------------------------------------------------------- dispersing
def wind_from_velocity(v) -> tuple[float, float]:
    """(horizontal speed [m/s], direction it blows from [deg, North towards East, in [0, 360)])."""
    vx, vy = float(v[0]), float(v[1])
    speed = math.hypot(vx, vy)
    if speed == 0.0:
        return 0.0, 0.0
    return speed, math.degrees(math.atan2(-vy, -vx)) % 360.0


def _apply(how, base, draw):
    if how == "set":
        return draw
    if how == "add":
        return base + draw
    return base * draw


def render_run(spec: CampaignSpec, index: int, values: dict) -> dict:
    """{file name: text} of run ``index`` with the dispersion ``values`` ({name: draw})."""
    base = spec.base
    docs = {"scenario": copy.deepcopy(P._read_toml(base.files["scenario"]))}
    for comp in COMPONENT_SECTIONS:
        docs[comp] = copy.deepcopy(P._read_toml(base.files[comp]))

    def table(section):
        doc = docs[section] if section in COMPONENT_SECTIONS else docs["scenario"]
        return doc.setdefault(section, {})

    wind_speed, wind_from = wind_from_velocity(base.wind.velocity_mps)
    virtual = False
    for name, d in spec.dispersions.items():
        draw = values[name]
        if d.param == "wind.speed_mps":
            wind_speed, virtual = _apply(d.how, wind_speed, draw), True
            continue
        if d.param == "wind.from_deg":
            wind_from, virtual = _apply(d.how, wind_from, draw), True
            continue
        t = table(d.section)
        base_value = getattr(getattr(base, d.section), d.key)
        if d.index is None:
            t[d.key] = _apply(d.how, base_value, draw)
        else:
            lst = list(t.get(d.key, base_value))
            lst[d.index] = _apply(d.how, base_value[d.index], draw)
            t[d.key] = lst
    if virtual:
        w_up = float(base.wind.velocity_mps[2])
        chi = math.radians(wind_from)
        table("wind")["velocity_mps"] = [-wind_speed * math.cos(chi), -wind_speed * math.sin(chi), w_up]

    scn = docs["scenario"]["scenario"]
    for comp in COMPONENT_SECTIONS:
        scn[comp] = f"{comp}.toml"
    scn["terrain"] = "terrain.asc"
    scn["name"] = f"{spec.name}-{index:04d}"
    head = (f"Campaign {spec.name!r} run {index} (seed {spec.seed}), written by towcable campaign from\n"
            f"{base.files['scenario']}; dispersed: " +
            ", ".join(f"{n} = {values[n]!r}" for n in spec.dispersions))
    files = {"scenario.toml": dumps_toml(docs["scenario"], head)}
    for comp in COMPONENT_SECTIONS:
        files[f"{comp}.toml"] = dumps_toml(docs[comp], f"Campaign {spec.name!r} run {index}: {comp}")
    files["terrain.asc"] = Path(base.terrain_path).read_text()
    return files


def inputs_digest(files: dict, fly_argv: list, command: list) -> str:
    """SHA-256 of everything that decides a run: its files, the fly options and the fly command."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    h.update(json.dumps([list(fly_argv), list(command)]).encode())
    return h.hexdigest()


def write_files(run_dir, files: dict) -> Path:
    """Write ``files`` into ``run_dir`` (only those whose text differs); returns the scenario path."""
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        p = d / name
        try:
            if p.read_text() == text:
                continue
        except (OSError, UnicodeDecodeError):
            pass
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(p)
    return d / "scenario.toml"


def validate_run(run_dir) -> str | None:
    """None if the run's scenario loads, else the loader's one-line reason."""
    try:
        P.load_scenario(Path(run_dir) / "scenario.toml")
    except ParamsError as exc:
        return str(exc)
    return None
