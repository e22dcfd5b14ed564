"""``towcable campaign SPEC [--out DIR] [--workers N] [--scheduler ADDRESS] [--runs N]``: a Monte-Carlo campaign.

SPEC is a campaign TOML (``params/campaigns/*.toml``, or a shipped campaign's bare name such as
``wind``): a base scenario, the number of runs, a seed, a miss threshold and the dispersions
(companion/campaign/spec.py).  Every run is one ``towcable fly`` of its own dispersed scenario in
``DIR/runs/NNNN/``, executed on Dask distributed: a LocalCluster (``--workers`` processes, default one
per core) or an existing scheduler (``--scheduler tcp://HOST:PORT``; its workers must see DIR).
Results: ``DIR/runs.csv``, ``DIR/summary.json``, ``DIR/figures/`` (companion/campaign/results.py).
Running the same command again resumes: finished runs are not flown again.  ``--runs N`` flies the first
N draws of the spec only (the same draws as the full campaign: a draw depends on the seed and its index).
At the end a table of the summary is printed (counts, completed % of the feasible draws, miss p50/p95/max,
closed vs open loop, least clearances and airspeed, replans, refused draws with their causes).
One flight is itself two busy processes (sim + companion): on a 2-core host 2 workers flew the 4-run
CI campaign in 31 s against 55 s with 1 worker; more workers than cores only slows each flight.
DIR defaults to ``out/campaign-<name>``.  Exit codes (README "Exit codes"): 0 when every flown run flew to
its end and left a report with its verdict, met or not (the campaign's own acceptance is its summary's
statistics, not the exit code); 1 when some run was aborted, crashed, timed out or was invalid, or on
Ctrl-C (results so far are written); a draw refused before flight because its scenario cannot fly is
counted apart and is no failure; 2 a bad spec or option (one line); 3 an internal error.
"""
from __future__ import annotations

from pathlib import Path

from towcable.errors import UserError

from . import cli_types as ct

HELP = "Monte-Carlo campaign: many dispersed `towcable fly` runs on Dask; runs.csv, summary.json, figures"


def add_arguments(ap):
    ap.add_argument("spec", type=ct.text("SPEC"), help="campaign spec TOML (e.g. params/campaigns/wind.toml, or 'wind')")
    ap.add_argument("--out", default=None, metavar="DIR", type=ct.text("DIR"),
                    help="output folder (default out/campaign-<name>)")
    ap.add_argument("--workers", type=ct.integer(1, 1024), default=None, metavar="N",
                    help="LocalCluster worker processes, one flight each (default: the number of cores)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", type=ct.dask_address(),
                    help="use this running Dask scheduler (tcp://HOST:PORT) instead of a LocalCluster")
    ap.add_argument("--runs", type=ct.integer(1, 1000000), default=None, metavar="N",
                    help="fly only the spec's first N draws (the same draws as the full campaign)")
    ap.add_argument("--only", default=None, metavar="I,J,...", type=ct.index_list(), help="fly only these run indices")
    ap.add_argument("--retry-failed", action="store_true", help="fly the runs that failed before once more")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    from .campaign.executor import run_campaign
    from .campaign.spec import load_spec

    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise UserError(f"--workers: must be in 1..1024 (got {args.workers})")
    if args.scheduler is not None:
        if args.workers is not None:
            raise UserError("--workers and --scheduler exclude each other (the scheduler has its own workers)")
        if "://" not in args.scheduler:
            raise UserError(f"--scheduler: expected an address like tcp://127.0.0.1:8786 (got {args.scheduler!r})")
    only = args.only
    spec = load_spec(args.spec)
    if args.runs is not None:
        if not 1 <= args.runs <= spec.runs:
            raise UserError(f"--runs: must be in 1..{spec.runs}, the spec's runs (got {args.runs})")
        import dataclasses
        spec = dataclasses.replace(spec, runs=args.runs)
    out = Path(args.out) if args.out else Path("out") / f"campaign-{spec.name}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: {exc.strerror or exc}") from None
    summ = run_campaign(spec, out, workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress,
                        only=only, retry_failed=args.retry_failed)
    from .campaign.results import format_table
    m = summ["miss_m"]
    c = summ["counts"]
    stats = (f"miss mean {m['mean']:.2f} m, median {m['median']:.2f} m, p95 {m['p95']:.2f} m, max {m['max']:.2f} m"
             if m["n"] else "no completed run")
    print(format_table(summ))
    print(f"towcable campaign {spec.name}: {c['ok']}/{spec.runs} completed ({c['failed']} failed, "
          f"{c['refused']} refused, {c['invalid']} invalid, {c['pending']} pending); {stats}; success "
          f"(miss <= {spec.miss_threshold_m:g} m) {summ['success_rate'] * 100:.0f}%; summary in {out / 'summary.json'}")
    lost = c["ok"] + c["failed"] - summ["completed"]       # flown, but no verdict of a flight flown to its end
    return ct.EXIT_MET if lost == 0 and c["invalid"] == 0 and c["pending"] == 0 else ct.EXIT_NOT_MET
