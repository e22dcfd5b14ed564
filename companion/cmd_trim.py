"""``towcable trim [SCENARIO] [--speed V] [--altitude H] [--heading CHI] [--json]``

The equilibrium of the towed system (steady level straight flight, cable steady relative to the
aircraft; companion.model.equilibrium) for a scenario, at its initial speed, height and heading
unless overridden.  Prints a table, or with ``--json`` one JSON object.  An equilibrium that cannot be
flown from there — the start under the aircraft's terrain clearance, outside the terrain grid or its
airspeed limits, a cable joint or tip not clear of the ground (companion/feasibility.py) — is one line
with the cause and the number instead, exit 2.
"""
from __future__ import annotations

import json

from towcable.errors import UserError

from . import cli_types as ct

HELP = "equilibrium (trim) of aircraft + cable in steady level flight"


def add_arguments(ap) -> None:
    ap.add_argument("scenario", nargs="?", default=None, type=ct.text("scenario"),
                    help="scenario file or shipped scenario name (default: the paper's)")
    ap.add_argument("--speed", default=None, type=ct.real(0.0, 1000.0, lo_open=True), metavar="V",
                    help="inertial speed V [m/s] (default: initial.speed_mps)")
    ap.add_argument("--altitude", default=None, type=ct.real(-1000.0, 30000.0), metavar="H",
                    help="aircraft height z [m] (default: initial.position_m z)")
    ap.add_argument("--heading", default=None, type=ct.real(-360.0, 360.0), metavar="CHI",
                    help="track chi [deg] (default: initial.heading_deg)")
    ap.add_argument("--links", default=None, type=ct.integer(1, 200), metavar="N",
                    help="number of cable links (default: the scenario's)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def run(args) -> int:
    from towcable.params import load_scenario, resolve_scenario
    from companion.model import build
    from companion.model.equilibrium import trim

    # the flags' values are checked by their argparse types (cli_types: finite, in range, links >= 1)
    speed, alt, heading, links = args.speed, args.altitude, args.heading, args.links
    s = load_scenario(resolve_scenario(args.scenario))
    speed = s.initial.speed_mps if speed is None else speed
    alt = s.initial.position_m[2] if alt is None else alt
    heading = s.initial.heading_deg if heading is None else heading
    model = build(s, links)
    e = trim(model, speed, alt, heading)
    from .feasibility import context, check_start
    fails, _ = check_start(s, context(s, model), e, speed=speed, altitude=alt, heading=heading)
    if fails:                       # e.g. the cable's tip under the ground: one line, exit 2
        raise UserError(fails[0].message)
    out = {
        "scenario": s.name, "speed": e.speed_mps, "altitude": e.altitude_m, "heading_deg": e.heading_deg,
        "alpha_deg": e.alpha_deg, "eta": e.eta, "mu_deg": e.mu_deg,
        "theta_deg": e.theta_deg, "phi_deg": e.phi_deg, "tension_N": e.tension_N, "tip": e.tip,
        "nodes": e.nodes.T.tolist(), "residual": e.residual,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"trim of scenario '{s.name}' ({model.n} links): V = {speed:g} m/s, z = {alt:g} m, chi = {heading:g} deg")
    print(f"  alpha  {e.alpha_deg:10.4f} deg")
    print(f"  eta    {e.eta:10.4f}     (thrust {e.eta * s.aircraft.thrust_max_N:.0f} N)")
    print(f"  mu     {e.mu_deg:10.4f} deg")
    print("  link   theta [deg]   phi [deg]   tension [N]")
    for j in range(model.n):
        print(f"  {j + 1:4d}  {e.theta_deg[j]:11.4f} {e.phi_deg[j]:11.4f} {e.tension_N[j]:13.1f}")
    print(f"  tip    x {e.tip[0]:.1f}  y {e.tip[1]:.1f}  z {e.tip[2]:.1f} m   (residual {e.residual:.1e})")
    return 0
