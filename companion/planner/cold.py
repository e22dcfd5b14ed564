"""How a cold solve (no previous plan) finds its start, for guess 'auto' (and 'turning').

1. **Several starts, the best kept** (``multistart``): the turning guesses of ``guess.py`` — a turn in each
   direction onto a straight line through the target, the cable trailing along the path — shorter path
   first.  The second direction is tried too when the first needs a turn of more than 90° and the other
   path is at most ``guess.SECOND_TURN_RATIO`` times as long (a turn-around: which way is better is not
   clear from the geometry), or when the first start failed; the descending straight guess is the last
   fallback.  Of the starts that converge, the lowest cost wins.  With guess 'auto' and N > COARSE_N
   these solves run on the planner's coarse mesh (cheap) and the winner is interpolated onto N.
2. **Hard first, then elastic** (``terminal_weight`` > 0, the in-flight first plan): the starts and the
   N-interval solve are of the *hard* problem (eqs 34-36 as equalities), so that the first plan in
   flight is the very plan ``towcable plan`` makes offline from the same state; the elastic problem is
   then solved warm from that optimum (primal and duals; a few iterations: where the hard problem is
   feasible the two optima differ by O(λ/w_miss)).  Here only the first start (and an ``also``) is tried
   on the hard problem; when it does not converge (the target is out of reach from this state), the
   elastic problem is solved from that start instead: the plan of least priced miss.
3. **A time limit ends the chain**: a solver call cut by its time limit (the flight's ``max_wall_time``)
   starts no further call; the cold solve returns that failed plan.

Every solver call is recorded in ``Plan.stages`` (mesh, guess, iterations, status, cost, time);
``Plan.solve_time_s`` is their sum, ``Plan.coarse_iterations`` the coarse mesh's share.
"""
from __future__ import annotations

from . import guess as _guess
from .warm import shifted

TIME_LIMITS = ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded")


def multistart(P, zeta0, p, starts, stages, fallbacks=True):
    """(best converged plan or None, the least infeasible failed one or None) of ``P`` over ``starts``
    (``guess.candidates``; module docstring).  ``fallbacks=False``: only the first start and those
    marked ``also``."""
    best, failed, tried = None, None, False
    for w0, info in starts:
        if tried and not info["also"] and (best is not None or not fallbacks):
            continue
        tried = True
        plan = P.run(zeta0, p, (info["T_lb"], info["T_ub"]), w0)
        stages.append(_stage(P, plan, info["guess"], p))
        if plan.success and (best is None or plan.cost < best.cost):
            best = plan
        elif not plan.success and (failed is None or plan.max_violation < failed.max_violation):
            failed = plan
        if out_of_time(plan):
            break
    return best, failed


def out_of_time(plan):
    """The solver's time limit (e.g. the flight's ``max_wall_time``) cut this call: no further starts."""
    return plan is not None and plan.status in TIME_LIMITS


def solve(planner, zeta0, p, T_lb, T_ub, T_guess=None):
    """A cold solve of ``planner`` from ``zeta0`` with parameters ``p`` (module docstring): the starts
    (on the coarse mesh with guess 'auto'), the winner on N (``_on_n``), then the elastic problem warm
    from the hard optimum (``_elastic_from_hard``)."""
    stages = []
    elastic = _is_elastic(planner, p)
    p_hard = planner.with_params(p, terminal_weight=0.0)
    seeder = planner.coarse or planner
    starts = _guess.candidates(seeder, zeta0, p[planner.pslice["target"]], T_lb, T_ub, T_guess)
    for _, info in starts:
        info.update(T_lb=T_lb, T_ub=T_ub)
    best, failed = multistart(seeder, zeta0, p_hard, starts, stages, fallbacks=not elastic)
    if best is None and elastic and not out_of_time(failed):   # out of reach from here: least priced miss
        best, failed = multistart(seeder, zeta0, p, starts[:1], stages)
    if best is None and out_of_time(failed):
        return _finish(planner, failed, stages)
    if seeder is not planner:
        best = _on_n(planner, zeta0, p, p_hard, (T_lb, T_ub, T_guess), best, starts, stages)
    elif best is None:
        best = failed
    return _finish(planner, _elastic_from_hard(planner, zeta0, p, (T_lb, T_ub), best, stages), stages)


def _on_n(planner, zeta0, p, p_hard, T_range, best, starts, stages):
    """The coarse mesh's winner ``best`` solved on the planner's N intervals (the elastic problem too when
    the hard one fails there); with no winner, one try on N from the first start."""
    T_lb, T_ub, T_guess = T_range
    elastic = _is_elastic(planner, p)
    if best is None:                  # no start converged on the coarse mesh: one try on N
        w0 = _guess.candidates(planner, zeta0, p[planner.pslice["target"]], T_lb, T_ub, T_guess)[0][0]
        best = planner.run(zeta0, p, (T_lb, T_ub), w0)
        stages.append(_stage(planner, best, starts[0][1]["guess"], p))
        return best
    p_n = p if _is_elastic(planner, best.params) else p_hard
    x0 = shifted(planner, best, 0.0)
    best = planner.run(zeta0, p_n, (T_lb, T_ub), x0)
    stages.append(_stage(planner, best, "coarse plan", p_n))
    if elastic and not best.success and p_n is p_hard and not out_of_time(best):
        best = planner.run(zeta0, p, (T_lb, T_ub), x0)
        stages.append(_stage(planner, best, "coarse plan", p))
    return best


def _elastic_from_hard(planner, zeta0, p, T_bounds, best, stages):
    """With an elastic ``p``: the elastic problem solved warm (primal and duals) from ``best``, the hard
    problem's optimum; ``best`` itself when that fails, or when ``p`` is hard or ``best`` failed."""
    if not (_is_elastic(planner, p) and best.success and not _is_elastic(planner, best.params)):
        return best
    final = planner.run(zeta0, p, T_bounds, best.w, best.lam_x, best.lam_g)
    stages.append(_stage(planner, final, "hard optimum", p))
    return final if final.success else best


def _finish(planner, final, stages):
    final.stages = stages
    final.solve_time_s = sum(s["time_s"] for s in stages)
    final.solve_cpu_s = sum(s["cpu_s"] for s in stages)
    final.coarse_iterations = sum(s["iterations"] for s in stages if s["nodes"] != planner.N)
    final.iterations = sum(s["iterations"] for s in stages if s["nodes"] == planner.N)
    return final


def _is_elastic(planner, p):
    """Whether parameter vector p prices the terminal miss instead of demanding it."""
    return p is not None and float(p[planner.pslice["w_miss"]][0]) > 0


def _stage(P, plan, what, p):
    return {"nodes": P.N, "guess": what, "elastic": _is_elastic(P, p),
            "iterations": int(plan.iterations), "status": plan.status, "success": bool(plan.success),
            "cost": float(plan.cost), "tf_s": float(plan.T), "time_s": float(plan.solve_time_s),
            "cpu_s": float(plan.solve_cpu_s)}
