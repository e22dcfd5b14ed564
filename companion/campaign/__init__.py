"""Monte-Carlo test campaigns: many dispersed scripted flights (``towcable fly``) on Dask distributed.

spec.py            campaign spec TOML (params/campaigns/*.toml): loading and one-line validation errors
dispersion.py      distributions sampled reproducibly from (seed, run index, variable)
scenario_writer.py each run's dispersed scenario files in DIR/runs/NNNN/ (truth, and the companion's belief);
                   the derived geometry keys (target offsets, heading offset, AGL, cable length, airspeed)
runner.py          one draw = one `towcable fly` subprocess (+ its open-loop twin): outcome ok / not met /
                   refused / failed, timeout, result parsing, one retry
executor.py        Dask LocalCluster or --scheduler; per-run result.json; resume
summary.py         summary.json's statistics; figures.py its figures
results.py         runs.csv, summary.json, the printed table, progress bar

# Which dispersions reach the flight
The run's scenario files are the *truth*: the sim flies them.  What the companion is given depends on
``[fly] belief``: "truth" (the default) hands it the same files, so it knows the dispersed wind, masses
and drag exactly (only sim-only keys, wind.turbulence_*, wind.seed, sim.*, cable youngs_modulus/damping,
are unknown to it); "nominal" writes its own belief scenario (belief/scenario.toml: base values, no wind
or a forecast with an error, its own terrain map) and starts it with `towcable fly --belief`; there a
dispersion reaches the companion only when it says ``known = true`` (scenario_writer.py).
  honoured by the sim (source checked): wind.velocity_mps (wind.speed_mps / wind.from_deg), aircraft.*
    (cd0, induced_drag_k, mass_kg via JSBSim properties), cable.cd_normal / cd_tangential, payload.mass_kg
    / cd / area_m2, initial.* (position, heading, speed: tests/test_campaign_e2e.py reads them back from
    the truth log), target.*, winch.*, wind.turbulence_intensity / turbulence_length_m / seed
    (sim/wind.py), sim.telemetry_latency_s, sim.noise_* and sim.noise_seed (noise on what the sim reports
    over MAVLink, never on its truth log: sim/mavlink_endpoint.py), and the other fault-injection keys of
    SimSettings (telemetry_drop, winch_stall_at_s, payload_gps_loss_*, gust_*).
  sim.telemetry_latency_s at or above the lockstep period (50 ms) stalls a lockstep flight: the shipped
    campaigns keep it below 40 ms.
"""
