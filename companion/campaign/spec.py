"""Campaign spec: a TOML file in ``params/campaigns/`` naming a base scenario, the number of runs, a seed
and the dispersed variables.  ``load_spec(path)`` validates everything and returns a frozen
:class:`CampaignSpec`; any problem raises :class:`towcable.params.ParamsError` whose message is one line
naming the file and the key::

    params/campaigns/wind.toml: dispersions.wind_speed.high: must be > low (0) (got -1)

Format (units in the key names; frames and units of the scenario keys as in towcable/params.py)::

    [campaign]
    name = "wind"                        # default: the file's stem
    scenario = "../scenarios/paper.toml" # relative to this file, or a shipped scenario's name
    runs = 50
    seed = 20261214
    miss_threshold_m = 10.0              # a run succeeds when it completes with miss_m <= this

    [fly]                                # how each run's `towcable fly` is called
    speed = 0.0                          # --speed (0: as fast as possible)
    lockstep = true                      # --lockstep (needed for faithful replanning at speed 0)
    open_loop = false                    # --open-loop
    timeout_s = 900.0                    # wall-clock limit of one flight (fly --timeout; killed up to 60 s later)
    retries = 1                          # a failed run is flown again this many times
    figures = false                      # the flight's own figures (slow; off by default)
    compare_open_loop = false            # fly every draw twice: as above and --open-loop (needs open_loop = false)
    belief = "truth"                     # the companion's scenario: "truth" (the run's scenario, as the sim's)
                                         # or "nominal" (its own belief file: base values + known dispersions)
    belief_wind = "calm"                 # with belief = "nominal": the companion's mean wind, "calm" (none) or
                                         # "forecast" (the true mean wind + a random error)
    forecast_error_mps = 1.0             # std of the forecast error per horizontal axis [m/s]

    [dispersions.wind_speed]             # one table per dispersed variable; the name is free
    param = "wind.speed_mps"             # what it changes (below)
    how = "set"                          # set (default) | add (to the base value) | scale (multiply it)
    dist = "uniform"                     # distribution and its parameters: companion/campaign/dispersion.py
    low = 0.0
    high = 8.0
    known = false                        # true: the companion's belief gets the drawn value as well

``param`` is ``SECTION.KEY`` for any key of the scenario's sections and component files (aircraft,
cable, payload, atmosphere, wind, initial, target, winch, planner, sim, companion — see
towcable/params.py),
``SECTION.KEY[i]`` for one element of a list (``initial.position_m[0]`` is the initial North
position), or one of the derived keys of :data:`VIRTUAL_PARAMS` (the envelope's geometry: wind speed and
direction, target offsets along and across the target line and its height above the terrain, heading
offset from the target line, cable length, start altitude, airspeed; their formulas are in
scenario_writer.py).  A derived key owns the scenario keys it writes: dispersing one of those as well is
an error.

``known`` (default false) decides what the companion's *belief* scenario holds when ``[fly] belief =
"nominal"``: a dispersion acts on the truth (the sim's scenario) only, unless it is known (the
companion's own settings, planner.* and companion.*, always reach it).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from towcable import params as P
from towcable.params import ParamsError

from .dispersion import Distribution, DistributionError, make_distribution

__all__ = ["CampaignSpec", "FlyOptions", "Dispersion", "load_spec", "SECTION_CLASSES", "VIRTUAL_PARAMS"]

# every section of the scenario loader: the component files and the scenario's own tables
SECTION_CLASSES = {"aircraft": P.Aircraft, "cable": P.Cable, "payload": P.Payload, **P.SCENARIO_SECTIONS}
COMPONENT_SECTIONS = ("aircraft", "cable", "payload")   # these live in their own files
# derived key -> (meaning, the scenario keys it writes: (section, key, element index or None = all))
VIRTUAL_PARAMS = {
    "wind.speed_mps": ("horizontal wind speed [m/s]", (("wind", "velocity_mps", 0), ("wind", "velocity_mps", 1))),
    "wind.from_deg": ("direction the wind blows from, deg from North towards East",
                      (("wind", "velocity_mps", 0), ("wind", "velocity_mps", 1))),
    "target.along_m": ("target offset along the base start->target line, towards the target [m]",
                       (("target", "position_m", 0), ("target", "position_m", 1), ("target", "position_m", 2))),
    "target.across_m": ("target offset across the base start->target line, to its right [m]",
                        (("target", "position_m", 0), ("target", "position_m", 1), ("target", "position_m", 2))),
    "target.height_agl_m": ("target height above the terrain at its (x, y) [m]", (("target", "position_m", 2),)),
    "initial.heading_offset_deg": ("start track minus the bearing from the start to the target [deg]",
                                   (("initial", "heading_deg", None),)),
    "initial.altitude_m": ("start altitude z above the local z = 0 [m]", (("initial", "position_m", 2),)),
    "initial.airspeed_mps": ("start airspeed in the run's mean wind (sets the ground speed V) [m/s]",
                             (("initial", "speed_mps", None),)),
    "cable.length_m": ("cable length, split over the model links as the base splits it [m]",
                       (("initial", "link_lengths_m", None), ("winch", "length_min_m", None),
                        ("winch", "length_max_m", None))),
}
HOWS = ("set", "add", "scale")
BELIEFS = ("truth", "nominal")
BELIEF_WINDS = ("calm", "forecast")


@dataclass(frozen=True)
class FlyOptions:
    speed: float = 0.0
    lockstep: bool = True
    open_loop: bool = False
    timeout_s: float = 900.0
    retries: int = 1
    figures: bool = False
    compare_open_loop: bool = False
    belief: str = "truth"
    belief_wind: str = "calm"
    forecast_error_mps: float = 1.0

    def argv(self) -> list[str]:
        """The `towcable fly` options these stand for (after SCENARIO and --out)."""
        a = ["--speed", f"{self.speed:g}", "--timeout", f"{self.timeout_s:g}", "--quiet"]
        if self.lockstep:
            a.append("--lockstep")
        elif self.speed != 1.0:
            a.append("--no-lockstep")
        if self.open_loop:
            a.append("--open-loop")
        if not self.figures:
            a.append("--no-figures")
        return a


@dataclass(frozen=True)
class Dispersion:
    name: str
    param: str            # as written: "initial.position_m[0]"
    section: str
    key: str
    index: int | None
    how: str
    dist: Distribution
    integer: bool         # the scenario key is an int
    known: bool = False   # the companion's belief gets the draw as well (fly.belief = "nominal")

    @property
    def writes(self) -> tuple:
        """The scenario elements this dispersion sets: ((section, key, index or None), ...)."""
        if self.param in VIRTUAL_PARAMS:
            return VIRTUAL_PARAMS[self.param][1]
        return ((self.section, self.key, self.index),)


@dataclass(frozen=True)
class CampaignSpec:
    path: Path
    name: str
    scenario_path: Path
    base: P.Scenario
    runs: int
    seed: int
    miss_threshold_m: float
    fly: FlyOptions
    dispersions: dict = field(default_factory=dict)   # name -> Dispersion, in file order

    @property
    def distributions(self) -> dict:
        return {n: d.dist for n, d in self.dispersions.items()}


_CAMPAIGN_KEYS = {"name", "scenario", "runs", "seed", "miss_threshold_m"}
_FLY_TYPES = {"speed": float, "lockstep": bool, "open_loop": bool, "timeout_s": float, "retries": int,
              "figures": bool, "compare_open_loop": bool, "belief": str, "belief_wind": str,
              "forecast_error_mps": float}


def _type_ok(v, tp):
    if tp is bool:
        return isinstance(v, bool)
    if tp is int:
        return isinstance(v, int) and not isinstance(v, bool)
    if tp is float:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    return isinstance(v, tp)


def _req(file, table, section, key, tp, check=None):
    where = f"{file}: {section}.{key}"
    if key not in table:
        raise ParamsError(f"{where}: missing")
    v = table[key]
    if not _type_ok(v, tp):
        raise ParamsError(f"{where}: must be {'a finite number' if tp is float else tp.__name__} "
                          f"(got {type(v).__name__} {P._show(v)})")
    if check is not None:
        msg = check(v)
        if msg:
            raise ParamsError(f"{where}: {msg}")
    return float(v) if tp is float else v


def _resolve_scenario(file: Path, rel) -> Path:
    where = f"{file}: campaign.scenario"
    if not isinstance(rel, str) or not rel.strip() or "\x00" in rel:
        raise ParamsError(f"{where}: must be a path relative to the campaign file or a shipped scenario's name "
                          f"(got {P._show(rel)})")
    cand = file.parent / rel
    try:
        if cand.is_file():
            return cand.resolve()
    except (OSError, ValueError):
        pass
    shipped = P.resolve_scenario(rel)
    try:
        if shipped.is_file():
            return shipped.resolve()
    except (OSError, ValueError):
        pass
    raise ParamsError(f"{where}: file not found: {cand}")


def _parse_param(file, name, text, base):
    """'section.key' / 'section.key[i]' / a virtual wind key -> (section, key, index, is_int)."""
    where = f"{file}: dispersions.{P._key(name)}.param"
    if not isinstance(text, str):
        raise ParamsError(f"{where}: must be str like \"wind.speed_mps\" (got {type(text).__name__} {P._show(text)})")
    if text in VIRTUAL_PARAMS:
        sec, key = text.split(".")
        return sec, key, None, False
    index = None
    body = text
    if text.endswith("]") and "[" in text:
        body, idx = text[:-1].split("[", 1)
        if not idx.isdigit():
            raise ParamsError(f"{where}: list index must be a non-negative integer (got {P._show(text)})")
        index = int(idx)
    if body.count(".") != 1:
        raise ParamsError(f"{where}: must be SECTION.KEY or SECTION.KEY[i] (got {P._show(text)})")
    sec, key = body.split(".")
    if sec not in SECTION_CLASSES:
        raise ParamsError(f"{where}: unknown section {P._key(sec)} (allowed: {', '.join(SECTION_CLASSES)})")
    fields = {f.name: f for f in dataclasses.fields(SECTION_CLASSES[sec])}
    if key not in fields:
        derived = [k for k in VIRTUAL_PARAMS if k.startswith(sec + '.')]
        extra = f", {', '.join(derived)}" if derived else ""
        raise ParamsError(f"{where}: unknown key {sec}.{P._key(key)} (allowed: {', '.join(fields)}{extra})")
    tp, elem = P._field_type(fields[key])
    base_value = getattr(getattr(base, sec), key)
    if tp is list:
        if index is None:
            raise ParamsError(f"{where}: {sec}.{key} is a list: disperse one element, e.g. {sec}.{key}[0]")
        if index >= len(base_value):
            raise ParamsError(f"{where}: index {index} out of range ({sec}.{key} has {len(base_value)} elements)")
        return sec, key, index, elem is int
    if index is not None:
        raise ParamsError(f"{where}: {sec}.{key} is not a list (no [index])")
    if tp not in (int, float):
        raise ParamsError(f"{where}: {sec}.{key} is {tp.__name__ if tp else 'not a number'}: only numeric keys "
                          f"can be dispersed")
    return sec, key, None, tp is int


def _dispersion(file, name, table, base) -> Dispersion:
    pre = f"{file}: dispersions.{P._key(name)}"
    if not isinstance(table, dict):
        raise ParamsError(f"{pre}: must be a table [dispersions.{P._key(name)}] (got {type(table).__name__})")
    if "param" not in table:
        raise ParamsError(f"{pre}.param: missing (the scenario key it changes, e.g. \"payload.mass_kg\")")
    sec, key, index, integer = _parse_param(file, name, table["param"], base)
    known = table.get("known", False)
    if not isinstance(known, bool):
        raise ParamsError(f"{pre}.known: must be true or false (got {P._show(known)})")
    how = table.get("how", "set")
    if how not in HOWS:
        raise ParamsError(f"{pre}.how: must be one of {', '.join(map(repr, HOWS))} (got {P._show(how)})")
    if "dist" not in table:
        raise ParamsError(f"{pre}.dist: missing (one of constant, uniform, normal, truncnormal, lognormal, "
                          f"triangular, choice, integers)")
    kind = table["dist"]
    params = {k: v for k, v in table.items() if k not in ("param", "how", "dist", "known")}
    try:
        dist = make_distribution(kind, params)
    except DistributionError as exc:
        msg = str(exc)
        k, _, rest = msg.partition(": ")
        raise ParamsError(f"{pre}.{k}: {rest}") from None
    # values must be numbers (ints for an int key)
    vals = dist.params.get("values", [dist.params["value"]] if kind == "constant" else [])
    for v in vals:
        if not _type_ok(v, int if integer else float):
            raise ParamsError(f"{pre}.{'values' if kind == 'choice' else 'value'}: every value must be "
                              f"{'an int' if integer else 'a finite number'} for {table['param']} (got {P._show(v)})")
    if integer and (how == "scale" or kind not in ("integers", "choice", "constant")):
        raise ParamsError(f"{pre}.dist: {table['param']} is an integer key: use dist integers, choice or "
                          f"constant with how set or add (got dist {kind!r}, how {how!r})")
    return Dispersion(name=name, param=table["param"], section=sec, key=key, index=index, how=how, dist=dist,
                      integer=integer, known=known)


def _fly_options(file, fly_t) -> FlyOptions:
    """The [fly] table, checked."""
    checks = {"speed": lambda v: None if v >= 0 else f"must be >= 0 (got {v})",
              "timeout_s": lambda v: None if v > 0 else f"must be > 0 (got {v})",
              "retries": lambda v: None if 0 <= v <= 5 else f"must be in [0, 5] (got {v})",
              "belief": lambda v: None if v in BELIEFS else f"must be one of {', '.join(map(repr, BELIEFS))} "
                                                            f"(got {P._show(v)})",
              "belief_wind": lambda v: None if v in BELIEF_WINDS else f"must be one of "
                                                                      f"{', '.join(map(repr, BELIEF_WINDS))} (got {P._show(v)})",
              "forecast_error_mps": lambda v: None if v >= 0 else f"must be >= 0 (got {v})"}
    fly = FlyOptions(**{k: _req(file, fly_t, "fly", k, tp, checks.get(k)) for k, tp in _FLY_TYPES.items()
                        if k in fly_t})
    if fly.compare_open_loop and fly.open_loop:
        raise ParamsError(f"{file}: fly.compare_open_loop: compares the closed loop with --open-loop: "
                          f"needs fly.open_loop = false")
    for k in ("belief_wind", "forecast_error_mps"):
        if k in fly_t and fly.belief != "nominal":
            raise ParamsError(f"{file}: fly.{k}: only with fly.belief = \"nominal\" (got belief {fly.belief!r})")
    return fly


def _check_derived_conflicts(file, disps):
    """A derived key owns the scenario elements it writes: no other dispersion may set them."""
    owner = {}
    for n, d in disps.items():
        if d.param in VIRTUAL_PARAMS:
            for w in d.writes:
                owner.setdefault(w, n)
    for n, d in disps.items():
        if d.param in VIRTUAL_PARAMS:
            continue
        for (sec, key, idx), o in owner.items():
            if (sec, key) == (d.section, d.key) and (idx is None or d.index is None or idx == d.index):
                raise ParamsError(f"{file}: dispersions.{n}.param: {d.param} is set by the derived key "
                                  f"{disps[o].param} of dispersions.{o}: disperse one or the other")


def _spec_file(path) -> Path:
    """The spec's path; a bare name (no suffix, not a file) is a shipped campaign."""
    file = Path(path)
    if not file.exists() and file.suffix != ".toml":
        shipped = P.params_dir() / "campaigns" / (file.name + ".toml")
        if file.parent == Path(".") and shipped.exists():
            file = shipped
    return file


def _campaign_table(file, doc) -> dict:
    allowed = ("campaign", "fly", "dispersions")
    unknown = sorted(set(doc) - set(allowed))
    if unknown:
        raise ParamsError(f"{file}: {P._key(unknown[0])}: unknown table (allowed: {', '.join(allowed)})")
    camp = doc.get("campaign")
    if not isinstance(camp, dict):
        raise ParamsError(f"{file}: campaign: missing table [campaign]" if camp is None
                          else f"{file}: campaign: must be a table [campaign]")
    bad = sorted(set(camp) - _CAMPAIGN_KEYS)
    if bad:
        raise ParamsError(f"{file}: campaign.{P._key(bad[0])}: unknown key (allowed: {', '.join(sorted(_CAMPAIGN_KEYS))})")
    name = camp.get("name", file.stem)
    if not isinstance(name, str) or not name or not P._BARE_KEY.fullmatch(name):
        raise ParamsError(f"{file}: campaign.name: must be a short name of letters, digits, _ and - (got {P._show(name)})")
    if "scenario" not in camp:
        raise ParamsError(f"{file}: campaign.scenario: missing (the base scenario, relative to this file)")
    return camp


def _fly_table(file, doc):
    fly_t = doc.get("fly", {})
    if not isinstance(fly_t, dict):
        raise ParamsError(f"{file}: fly: must be a table [fly]")
    bad = sorted(set(fly_t) - set(_FLY_TYPES))
    if bad:
        raise ParamsError(f"{file}: fly.{P._key(bad[0])}: unknown key (allowed: {', '.join(_FLY_TYPES)})")
    return _fly_options(file, fly_t)


def _dispersions(file, doc, base) -> dict:
    disp_t = doc.get("dispersions", {})
    if not isinstance(disp_t, dict):
        raise ParamsError(f"{file}: dispersions: must be tables [dispersions.NAME]")
    disps = {}
    seen = {}
    for dname, table in disp_t.items():
        if not P._BARE_KEY.fullmatch(str(dname)):
            raise ParamsError(f"{file}: dispersions.{P._key(dname)}: name must be letters, digits, _ and -")
        d = _dispersion(file, dname, table, base)
        target = (d.section, d.key, d.index)
        if target in seen:
            raise ParamsError(f"{file}: dispersions.{dname}.param: {d.param} is already dispersed by "
                              f"dispersions.{seen[target]}")
        seen[target] = dname
        disps[dname] = d
    _check_derived_conflicts(file, disps)
    return disps


def load_spec(path) -> CampaignSpec:
    """Read and validate a campaign spec and its base scenario.  Raises :class:`ParamsError` (one line)."""
    file = _spec_file(path)
    doc = P._read_toml(file)
    file = file.resolve() if file.exists() else file
    camp = _campaign_table(file, doc)
    name = camp.get("name", file.stem)
    scn_path = _resolve_scenario(file, camp["scenario"])
    runs = _req(file, camp, "campaign", "runs", int, lambda v: None if 1 <= v <= 100000 else f"must be in [1, 100000] (got {v})")
    seed = _req(file, camp, "campaign", "seed", int, lambda v: None if v >= 0 else f"must be >= 0 (got {v})")
    thr = _req(file, camp, "campaign", "miss_threshold_m", float, lambda v: None if v > 0 else f"must be > 0 (got {v})")
    fly = _fly_table(file, doc)
    base = P.load_scenario(scn_path)   # its own ParamsError names its own file
    disps = _dispersions(file, doc, base)
    return CampaignSpec(path=file, name=name, scenario_path=scn_path, base=base, runs=runs, seed=seed,
                        miss_threshold_m=thr, fly=fly, dispersions=disps)
