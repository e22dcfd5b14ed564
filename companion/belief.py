"""The companion's belief of the world for ``towcable fly``: its scenario without the truth it cannot know.

``towcable fly SCENARIO`` gives the sim SCENARIO (the truth).  Unless ``--belief FILE`` names the
companion's own scenario, it writes the companion's belief, ``DIR/companion/belief.toml``: the
scenario's own tables, with

  * ``[wind]``: only ``velocity_mps``, the wind the companion is told (its wind estimate's prior,
    companion/wind.py), by ``--belief-wind``:
        ``auto``      (default) the forecast if the scenario has one (``wind.forecast_mps``), else calm
        ``calm``      [0, 0, 0]
        ``forecast``  ``wind.forecast_mps`` (a scenario without one is a one-line error)
        ``truth``     the scenario's own mean wind (what every flight was told before issue 13)
    and none of the sim-only keys (turbulence);
  * no ``[sim]`` (the sim's own settings: fault injection, sensor noise, the truth cable);
  * the component files (aircraft, cable, payload: the nominal values; terrain: the map) named by
    absolute path, the companion's copies of what it is given.

The belief is a scenario like any other (towcable/params.py validates it when the companion loads it).
"""
from __future__ import annotations

import tomllib
from pathlib import Path

from towcable.errors import UserError

__all__ = ["BELIEF_WINDS", "belief_wind", "write_belief"]

BELIEF_WINDS = ("auto", "calm", "forecast", "truth")
_COMPONENTS = ("aircraft", "cable", "payload", "terrain")


def belief_wind(scenario, mode="auto") -> tuple[list, str]:
    """(the wind the companion is told [m/s, x N, y E, z up], what it is: "calm" | "forecast" | "truth")."""
    if mode not in BELIEF_WINDS:
        raise UserError(f"--belief-wind: must be one of {', '.join(BELIEF_WINDS)} (got {mode!r})")
    forecast = list(scenario.wind.forecast_mps)
    if mode == "forecast" and not forecast:
        raise UserError(f"--belief-wind forecast: {scenario.path} has no wind.forecast_mps")
    if mode == "truth":
        return [float(c) for c in scenario.wind.velocity_mps], "truth"
    if mode in ("forecast", "auto") and forecast:
        return [float(c) for c in forecast], "forecast"
    return [0.0, 0.0, 0.0], "calm"


def write_belief(scenario, out_dir, mode="auto") -> tuple[Path, str]:
    """Write ``out_dir/belief.toml`` (module docstring); returns (its path, the kind of wind it holds)."""
    from .campaign.scenario_writer import dumps_toml
    wind, kind = belief_wind(scenario, mode)
    doc = tomllib.loads(Path(scenario.path).read_text())
    scn = dict(doc["scenario"])
    for comp in _COMPONENTS:
        scn[comp] = str(Path(scenario.files[comp]).resolve())
    scn["name"] = f"{scn.get('name', Path(scenario.path).stem)}-belief"
    out = {"scenario": scn}
    for sec, table in doc.items():
        if sec not in ("scenario", "sim", "wind"):
            out[sec] = table
    out["wind"] = {"velocity_mps": wind}
    path = Path(out_dir) / "belief.toml"
    head = (f"The companion's belief of {scenario.path} (written by towcable fly, companion/belief.py):\n"
            f"its wind is {kind}; no [sim]; the component files of the scenario.")
    try:
        path.write_text(dumps_toml(out, head))
    except OSError as exc:
        raise UserError(f"{path}: {exc.strerror or exc}") from None
    return path, kind
