"""towcable companion: the planner's model (its *belief* of the world), the optimal tip-guidance
planner, and the process that flies the plan over MAVLink.  It knows only its scenario file and what
arrives over MAVLink; it never imports ``sim``.

Where to look:

    model/            the belief: Kane's model of aircraft + cable + payload (paper §2), trim, the integrator
    planner/          the OCP (paper §3-4), its transcriptions and solvers; ``backend.py`` the planner on
                      sim time as the flight uses it
    flight/           the closed-loop flight: ``laws.py`` where a setpoint is computed, ``replanner.py``
                      where a replan is scheduled, ``supervisor.py`` where a fault is reacted to
    deliver/          the soft delivery: an orbit holding the payload slow over the target
    campaign/         Monte-Carlo campaigns of dispersed flights on Dask
    link.py           the MAVLink link to the vehicle; ``latency.py`` how far the vehicle's clock runs ahead
    estimator.py      telemetry -> the eq-28 state; ``observer.py`` the shadow cable and tip bias,
                      ``cable_ekf.py`` the cable filter, ``wind.py`` the wind estimate
    setpoints.py      the model's (gamma, chi, alpha, mu) <-> the vehicle's body attitude
    terrain.py        the companion's own terrain (SVD, eq 38); ``feasibility.py`` the checks before a flight
    vehicle_limits.py the vehicle's limits and parameters as found at connect, and handed back
    report.py         the flight's record and report; ``verdict.py`` its verdict from the sim's truth;
                      ``figures_flight.py`` its figures
    cli.py            the ``towcable`` command line: ``cmd_<name>.py`` per command, ``cli_types.py`` the
                      flags' types; ``fly_procs.py`` the sim and companion processes of ``towcable fly``,
                      ``belief.py`` the companion's scenario for it; ``gcs.py``, ``signing.py`` ground
                      stations and MAVLink signing
"""
