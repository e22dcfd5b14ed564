"""Optimal tip-guidance planner (paper §3-4, eqs 27-38).

Pieces (each swappable):

    declare.py          a small declarative OCP container (states, controls, algebraics, parameters,
                        dynamics, integral cost, path and final constraints, free final time)
    ocp.py              the tow problem declared with it, reading like eqs (27)-(38)
    hermite_simpson.py  Hermite–Simpson transcription (separated form, scaled variables, one point
                        Function mapped over the 2N+1 collocation points) and exact derivatives assembled
                        from one point's Jacobian/Hessian
    fatrop_hs.py        the same collocation rewritten stage by stage for fatrop
    compiled.py         gcc of the two point-derivative Functions, cached on disk
    planner.py          Planner: model + equilibrium (eq. 31) + NLP + IPOPT/fatrop; cold, warm and
                        shrinking-horizon solves, parameters (target, tip offset, terminal weight, wind); Plan
    cold.py             how a cold solve starts: several turning guesses (coarse mesh), the best kept;
                        the hard problem first, the elastic one warm from it
    guess.py            initial guesses: straight (the paper's), descending, turn-then-straight with the
                        cable trailing along the path
    dubins.py           turn-then-straight (CS) paths and the path-length lower bound
    warm.py             a plan's primal and duals moved onto a shrunk horizon (replanning)
    diagnose.py         which constraint binds at a failed solve's last iterate, by name and time
    air_envelope.py     airspeed, load factor, bank and stall margins along a plan (plan.json)
    result.py           interpolation as the collocation implies, propagated check, clearances,
                        plan.json / trajectory.csv
    figures.py          paper Figs 3-5 style plots and the terrain map
    model_adapter.py    the model the planner builds on (companion.model) and its implicit ζ̇(ζ,u,q̈)
    terrain_adapter.py  companion.terrain.SVDTerrain as CasADi h(x, y)
    backend.py          the planner as the flight uses it: plans on absolute sim time, latency prediction
"""
