"""One run's dispersed scenario, as files: ``scenario.toml`` + ``aircraft.toml``, ``cable.toml``,
``payload.toml`` and a copy of the terrain grid ``terrain.asc``, all in the run's folder
``DIR/runs/NNNN/`` so the folder is a self-contained scenario (``towcable fly DIR/runs/0007/scenario.toml``
flies run 7 again; it also travels as text to a Dask worker on another machine).  This is the *truth*:
the sim flies it.  With ``[fly] belief = "nominal"`` the folder also holds the companion's *belief*,
``belief/scenario.toml`` + its own component files and terrain map (below).

The base scenario's own TOML tables are copied and only the dispersed keys change (keys the base
file leaves at their default are written explicitly when dispersed).  ``how``: ``set`` replaces the
value, ``add`` adds the draw to the base value, ``scale`` multiplies the base value by it (for a
derived key: the base scenario's value of the derived quantity, e.g. its heading offset).

Derived keys (towcable/params.py frame: x North, y East, z up [m]; angles from North towards East).
The *target line* runs from the base start S0 = initial.position_m[0:2] to the base target
T0 = target.position_m[0:2]: unit vector u = (T0 - S0)/|T0 - S0|, its right-hand normal r = (-u_y, u_x)
(to the right of a traveller from S0 to T0).  h(x, y) is the truth terrain: the bicubic interpolating
spline of the run's grid, as the sim has it (companion/report.py _grid_height)::

    wind.speed_mps V_w, wind.from_deg chi_w   wind.velocity_mps = [-V_w cos chi_w, -V_w sin chi_w, w_up]
    target.along_m a, target.across_m c       target (x, y) = T0 + a u + c r;  z = h(x, y) + AGL, with AGL the
                                              base target's height above its terrain (or the draw below)
    target.height_agl_m AGL                   target z = h(x_t, y_t) + AGL at the run's target (x_t, y_t)
    cable.length_m L                          initial.link_lengths_m = L l_i / sum(l): split as the base splits
                                              it; winch.length_min_m / length_max_m scaled by the same ratio,
                                              so the start upper link sits inside them as in the base
    initial.altitude_m z_0                    initial.position_m[2] = z_0 (above the local z = 0)
    initial.heading_offset_deg d              initial.heading_deg = bearing(S -> T) + d, wrapped to (-180, 180],
                                              with S, T the RUN's start and target (after their dispersions)
    initial.airspeed_mps A                    initial.speed_mps = the ground speed V along the start track chi at
                                              which the airspeed in the run's mean wind w is A:
                                              |V e - w_h|^2 + w_up^2 = A^2, e = (cos chi, sin chi):
                                              V = w_h.e + sqrt(A^2 - w_up^2 - |w_h|^2 + (w_h.e)^2)

(base values of the wind keys from the base velocity when only one of them is dispersed).

Belief (``[fly] belief = "nominal"``; issue 13): the companion's scenario is the base scenario with only
the *known* dispersions (``known = true``; a dispersion of the companion's own settings, the sections
``planner`` and ``companion`` (COMPANION_SECTIONS), always counts as known).  Each dispersion writes scenario elements (VIRTUAL_PARAMS in
spec.py lists a derived key's); an element gets the truth's value in the belief when every dispersion
that wrote it is known, else keeps the base value — so a known heading offset gives the belief the true
heading, and a target moved by a known along-offset and an unknown across-offset stays at the base
target.  The belief's mean wind, unless its horizontal components were written by known dispersions:
``belief_wind = "calm"`` none, ``"forecast"`` the true mean wind plus an error drawn per horizontal axis
from normal(0, ``forecast_error_mps``) (generator of (seed, run, "belief.forecast_error")).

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

from .dispersion import run_generator
from .spec import COMPONENT_SECTIONS, VIRTUAL_PARAMS, CampaignSpec

__all__ = ["render_run", "write_files", "dumps_toml", "inputs_digest", "wind_from_velocity", "bearing_deg",
           "wrap_deg", "target_line", "airspeed_of", "ground_speed_for", "terrain_height", "run_geometry",
           "validate_run", "BELIEF_DIR"]

BELIEF_DIR = "belief"           # the companion's scenario files, inside the run folder
COMPANION_SECTIONS = ("planner", "companion")   # the companion's own settings: never a truth-only draw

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


# ------------------------------------------------------------------------------------- geometry
def wind_from_velocity(v) -> tuple[float, float]:
    """(horizontal speed [m/s], direction it blows from [deg, North towards East, in [0, 360)])."""
    vx, vy = float(v[0]), float(v[1])
    speed = math.hypot(vx, vy)
    if speed == 0.0:
        return 0.0, 0.0
    return speed, math.degrees(math.atan2(-vy, -vx)) % 360.0


def bearing_deg(frm, to) -> float:
    """Bearing of ``to`` seen from ``frm`` ((x North, y East) pairs), deg from North towards East."""
    return math.degrees(math.atan2(float(to[1]) - float(frm[1]), float(to[0]) - float(frm[0])))


def wrap_deg(a: float) -> float:
    """An angle in (-180, 180] deg."""
    a = math.fmod(float(a), 360.0)
    if a > 180.0:
        a -= 360.0
    elif a <= -180.0:
        a += 360.0
    return a


def target_line(base) -> tuple[tuple, tuple]:
    """(u, r): unit vector from the base start to the base target and its right-hand normal (x N, y E)."""
    s, t = base.initial.position_m, base.target.position_m
    dx, dy = float(t[0]) - float(s[0]), float(t[1]) - float(s[1])
    n = math.hypot(dx, dy)
    if n == 0.0:
        raise ParamsError(f"{base.path}: target.position_m: the base target is straight below the start: no "
                          f"target line for target.along_m / across_m / initial.heading_offset_deg")
    return (dx / n, dy / n), (-dy / n, dx / n)


def airspeed_of(speed_mps, heading_deg, wind) -> float:
    """Airspeed [m/s] of level flight at ground speed V along track chi in the mean wind (x N, y E, z up)."""
    c = math.radians(heading_deg)
    return math.sqrt((speed_mps * math.cos(c) - wind[0]) ** 2 + (speed_mps * math.sin(c) - wind[1]) ** 2
                     + wind[2] ** 2)


def ground_speed_for(airspeed_mps, heading_deg, wind) -> float | None:
    """The ground speed V along track chi whose airspeed in ``wind`` is ``airspeed_mps`` (None: the
    crosswind or vertical wind alone exceeds that airspeed)."""
    c = math.radians(heading_deg)
    we = wind[0] * math.cos(c) + wind[1] * math.sin(c)
    disc = airspeed_mps ** 2 - wind[2] ** 2 - (wind[0] ** 2 + wind[1] ** 2) + we ** 2
    if disc < 0.0:
        return None
    v = we + math.sqrt(disc)
    return v if v > 0.0 else None


_HEIGHT_FNS: dict = {}


def terrain_height(scenario):
    """h(x, y) [m] of the scenario's terrain grid as the sim's truth has it (cached per grid file)."""
    key = str(scenario.terrain_path)
    if key not in _HEIGHT_FNS:
        from ..report import _grid_height
        _HEIGHT_FNS[key] = _grid_height(scenario)
    fn = _HEIGHT_FNS[key]
    return lambda x, y: float(fn(float(x), float(y)))


def run_geometry(scenario) -> dict:
    """The envelope's geometry of a loaded scenario: heading offset from the start->target bearing [deg],
    horizontal start->target distance [m], target height above the terrain [m], cable length [m], start
    altitude [m], start airspeed in the mean wind [m/s]."""
    s, t = scenario.initial.position_m, scenario.target.position_m
    h = terrain_height(scenario)
    return {"heading_offset_deg": wrap_deg(scenario.initial.heading_deg - bearing_deg(s, t)),
            "distance_m": math.hypot(t[0] - s[0], t[1] - s[1]), "target_agl_m": t[2] - h(t[0], t[1]),
            "cable_length_m": scenario.initial.cable_length_m, "altitude_m": s[2],
            "airspeed_mps": airspeed_of(scenario.initial.speed_mps, scenario.initial.heading_deg,
                                        scenario.wind.velocity_mps),
            "target_m": list(t)}


# ------------------------------------------------------------------------------------- dispersing
def _apply(how, base, draw):
    if how == "set":
        return draw
    if how == "add":
        return base + draw
    return base * draw


class _Docs:
    """The TOML documents of one scenario being written (scenario + component files), read through to
    the base scenario's values for keys the documents leave at their defaults."""

    def __init__(self, base):
        self.base = base
        self.docs = {"scenario": copy.deepcopy(P._read_toml(base.files["scenario"]))}
        for comp in COMPONENT_SECTIONS:
            self.docs[comp] = copy.deepcopy(P._read_toml(base.files[comp]))

    def table(self, section) -> dict:
        doc = self.docs[section] if section in COMPONENT_SECTIONS else self.docs["scenario"]
        return doc.setdefault(section, {})

    def get(self, section, key):
        t = self.table(section)
        return copy.deepcopy(t[key] if key in t else getattr(getattr(self.base, section), key))

    def set(self, section, key, value):
        self.table(section)[key] = value


class _Render:
    """Applies one run's draws to the truth documents and records which dispersions wrote each element."""

    def __init__(self, spec: CampaignSpec, values: dict):
        self.spec, self.values, self.base = spec, values, spec.base
        self.doc = _Docs(spec.base)
        self.writers: dict = {}           # (section, key, index or None) -> {dispersion names}
        self.by_param = {d.param: n for n, d in spec.dispersions.items()}

    def _wrote(self, section, key, index, names):
        if names:
            self.writers.setdefault((section, key, index), set()).update(names)

    def draw(self, param, base_value):
        """(value after `how`, [name]) of the dispersion of derived ``param``, or (base_value, [])."""
        n = self.by_param.get(param)
        if n is None:
            return base_value, []
        return _apply(self.spec.dispersions[n].how, base_value, self.values[n]), [n]

    def plain(self):
        for name, d in self.spec.dispersions.items():
            if d.param in VIRTUAL_PARAMS:
                continue
            base_value = getattr(getattr(self.base, d.section), d.key)
            if d.index is None:
                self.doc.set(d.section, d.key, _apply(d.how, base_value, self.values[name]))
            else:
                lst = list(self.doc.get(d.section, d.key))
                lst[d.index] = _apply(d.how, base_value[d.index], self.values[name])
                self.doc.set(d.section, d.key, lst)
            self._wrote(d.section, d.key, d.index, [name])

    def wind(self):
        speed0, from0 = wind_from_velocity(self.base.wind.velocity_mps)
        speed, n1 = self.draw("wind.speed_mps", speed0)
        frm, n2 = self.draw("wind.from_deg", from0)
        if n1 or n2:
            v = self.doc.get("wind", "velocity_mps")
            chi = math.radians(frm)
            self.doc.set("wind", "velocity_mps", [-speed * math.cos(chi), -speed * math.sin(chi), float(v[2])])
            for i in (0, 1):
                self._wrote("wind", "velocity_mps", i, n1 + n2)

    def target(self):
        h = terrain_height(self.base)
        t0 = self.base.target.position_m
        along, na = self.draw("target.along_m", 0.0)
        across, nc = self.draw("target.across_m", 0.0)
        agl, nh = self.draw("target.height_agl_m", t0[2] - h(t0[0], t0[1]))
        if not (na or nc or nh):
            return
        t = list(self.doc.get("target", "position_m"))
        if na or nc:
            u, r = target_line(self.base)
            t[0] = t0[0] + along * u[0] + across * r[0]
            t[1] = t0[1] + along * u[1] + across * r[1]
        t[2] = h(t[0], t[1]) + agl
        self.doc.set("target", "position_m", t)
        for i in (0, 1):
            self._wrote("target", "position_m", i, na + nc)
        self._wrote("target", "position_m", 2, na + nc + nh)

    def cable(self):
        links0 = list(self.base.initial.link_lengths_m)
        length, n = self.draw("cable.length_m", float(sum(links0)))
        if not n:
            return
        if not length > 0:
            raise ParamsError(f"{self.spec.path}: dispersions.{n[0]}: cable.length_m must be > 0 (got {length!r})")
        ratio = length / float(sum(links0))
        self.doc.set("initial", "link_lengths_m", [x * ratio for x in links0])
        self.doc.set("winch", "length_min_m", self.base.winch.length_min_m * ratio)
        self.doc.set("winch", "length_max_m", self.base.winch.length_max_m * ratio)
        for key in ("link_lengths_m", "length_min_m", "length_max_m"):
            self._wrote("initial" if key == "link_lengths_m" else "winch", key, None, n)

    def start(self):
        p0 = self.base.initial.position_m
        alt, n = self.draw("initial.altitude_m", float(p0[2]))
        if n:
            p = list(self.doc.get("initial", "position_m"))
            p[2] = alt
            self.doc.set("initial", "position_m", p)
            self._wrote("initial", "position_m", 2, n)
        b = self.base.initial
        off0 = wrap_deg(b.heading_deg - bearing_deg(b.position_m, self.base.target.position_m))
        off, n = self.draw("initial.heading_offset_deg", off0)
        if n:
            brg = bearing_deg(self.doc.get("initial", "position_m"), self.doc.get("target", "position_m"))
            self.doc.set("initial", "heading_deg", wrap_deg(brg + off))
            self._wrote("initial", "heading_deg", None, n)
        air, n = self.draw("initial.airspeed_mps", airspeed_of(b.speed_mps, b.heading_deg, self.base.wind.velocity_mps))
        if n:
            w, chi = self.doc.get("wind", "velocity_mps"), self.doc.get("initial", "heading_deg")
            v = ground_speed_for(air, chi, w)
            if v is None:
                raise ParamsError(f"{self.spec.path}: dispersions.{n[0]}: airspeed {air:.3g} m/s cannot be flown "
                                  f"along track {chi:.1f} deg in the wind {[round(x, 2) for x in w]} m/s")
            self.doc.set("initial", "speed_mps", v)
            self._wrote("initial", "speed_mps", None, n)

    def truth(self) -> _Docs:
        self.plain()
        self.wind()
        self.target()
        self.cable()
        self.start()
        return self.doc

    def belief(self, index) -> _Docs:
        """The companion's documents (module docstring): base + elements written only by known dispersions."""
        known = {n for n, d in self.spec.dispersions.items() if d.known or d.section in COMPANION_SECTIONS}
        b = _Docs(self.base)
        copied = set()
        for (sec, key, idx), names in self.writers.items():
            if not names <= known:
                continue
            value = self.doc.get(sec, key)
            if idx is not None:
                lst = list(b.get(sec, key))
                lst[idx] = value[idx]
                value = lst
            b.set(sec, key, value)
            copied.add((sec, key, idx))
        fly = self.spec.fly
        w_true, w = self.doc.get("wind", "velocity_mps"), list(b.get("wind", "velocity_mps"))
        err = [0.0, 0.0, 0.0]
        if fly.belief_wind == "forecast":
            g = run_generator(self.spec.seed, index, "belief.forecast_error")
            err[:2] = [float(x) for x in g.normal(0.0, 1.0, 2) * fly.forecast_error_mps]
        for i in range(3):
            if ("wind", "velocity_mps", i) not in copied:
                w[i] = float(w_true[i]) + err[i] if fly.belief_wind == "forecast" else 0.0
        b.set("wind", "velocity_mps", w)
        return b


def _files(spec, index, docs: _Docs, head: str, prefix: str = "") -> dict:
    scn = docs.docs["scenario"]["scenario"]
    for comp in COMPONENT_SECTIONS:
        scn[comp] = f"{comp}.toml"
    scn["terrain"] = "terrain.asc"
    files = {f"{prefix}scenario.toml": dumps_toml(docs.docs["scenario"], head)}
    for comp in COMPONENT_SECTIONS:
        files[f"{prefix}{comp}.toml"] = dumps_toml(docs.docs[comp], f"Campaign {spec.name!r} run {index}: {comp}"
                                                   + (" (the companion's belief)" if prefix else ""))
    files[f"{prefix}terrain.asc"] = Path(spec.base.terrain_path).read_text()
    return files


def render_run(spec: CampaignSpec, index: int, values: dict) -> dict:
    """{file name: text} of run ``index`` with the dispersion ``values`` ({name: draw}); raises
    :class:`ParamsError` (one line) for a draw no scenario can hold (e.g. an airspeed below the crosswind)."""
    r = _Render(spec, values)
    truth = r.truth()
    truth.docs["scenario"]["scenario"]["name"] = f"{spec.name}-{index:04d}"
    drawn = ", ".join(f"{n} = {values[n]!r}" for n in spec.dispersions)
    head = (f"Campaign {spec.name!r} run {index} (seed {spec.seed}), written by towcable campaign from\n"
            f"{spec.base.files['scenario']}; dispersed: " + drawn)
    files = _files(spec, index, truth, head)
    if spec.fly.belief == "nominal":
        belief = r.belief(index)
        belief.docs["scenario"]["scenario"]["name"] = f"{spec.name}-{index:04d}-belief"
        known = [n for n, d in spec.dispersions.items() if d.known or d.section in COMPANION_SECTIONS]
        bhead = (f"Campaign {spec.name!r} run {index}: the companion's belief (base scenario "
                 f"{spec.base.files['scenario']}; known dispersions: {', '.join(known) or 'none'}; "
                 f"wind: {spec.fly.belief_wind})")
        files.update(_files(spec, index, belief, bhead, prefix=BELIEF_DIR + "/"))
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
        p.parent.mkdir(parents=True, exist_ok=True)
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
    """None if the run's scenario (and its belief, if any) loads, else the loader's one-line reason."""
    for rel in ("scenario.toml", f"{BELIEF_DIR}/scenario.toml"):
        p = Path(run_dir) / rel
        if rel != "scenario.toml" and not p.is_file():
            continue
        try:
            P.load_scenario(p)
        except ParamsError as exc:
            return str(exc)
    return None
