"""Soft delivery (issue 16): the payload held slow over the target by an orbit, planned on the
companion's model with the planner's machinery (companion/planner: declare.py's OCP, Hermite–Simpson,
IPOPT with compiled exact derivatives).

    steady.py    the steady circular orbit in calm air (a relative equilibrium, by root finding) and the
                 pendulum estimate: the guess of the lap and an independent check of it
    envelope.py  one leg as an OCP: the tow problem of planner/ocp.py without its rendezvous, plus the
                 airspeed (in the wind) and load-factor limits; the limits evaluated along a trajectory
    orbit.py     the lap: a periodic OCP of free period, minimising the tip's speed, distance from the
                 target and height error
    fourier.py   the lap as a smooth periodic function of its phase (the entry's free join phase)
    entry.py     straight tow (or any state) -> a point of the lap at a free phase: spiral entry, lowering
    exit.py      the lap -> wings level, climbing, the payload clear of the ground
    guide.py     a simple guidance law flown on the model: the entry's and exit's initial guesses
    nlp.py, leg.py   IPOPT on a transcribed leg; a solved leg as the planner's result module reads it
    plan.py      DeliveryPlanner / DeliveryPlan: entry + dwell (whole laps) + exit on one clock
    report.py    plan.json figures of merit, propagated checks, trajectory.csv
    cli.py       ``towcable plan SCENARIO --mode deliver``

For a flight: ``DeliveryPlanner(scenario)`` builds once; ``.plan(zeta)`` (ζ of eq. 28, e.g. the measured
state) returns a ``DeliveryPlan`` whose ``state_at(t)``, ``control_at(t)`` and ``segment_at(t)`` give the
planned ζ(t), u(t) = [l̈1, η, α̇, μ̇] and phase on the plan's clock; the lap is solved once and reused.
"""
