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
                        shrinking-horizon solves; Plan
    result.py           interpolation as the collocation implies, propagated check, clearances,
                        plan.json / trajectory.csv
    figures.py          paper Figs 3-5 style plots and the terrain map
    model_adapter.py    the model the planner builds on (companion.model) and its implicit ζ̇(ζ,u,q̈)
    terrain_adapter.py  companion.terrain.SVDTerrain as CasADi h(x, y)
    backend.py          the planner as the flight uses it: plans on absolute sim time, latency prediction
"""
