"""Monte-Carlo test campaigns: many dispersed scripted flights (``towcable fly``) on Dask distributed.

spec.py            campaign spec TOML (params/campaigns/*.toml): loading and one-line validation errors
dispersion.py      distributions sampled reproducibly from (seed, run index, variable)
scenario_writer.py each run's dispersed scenario files in DIR/runs/NNNN/
runner.py          one run = one `towcable fly` subprocess (timeout, result parsing, one retry)
executor.py        Dask LocalCluster or --scheduler; per-run result.json; resume
results.py         runs.csv, summary.json, figures, progress bar

# Which dispersions reach the flight (2026-12-14)
Every dispersed key is written into the run's scenario files, which `towcable fly` hands to BOTH the sim
and the companion: the companion plans with the dispersed values too (it "knows" the dispersed wind,
masses and drag exactly); only sim-only keys (wind.turbulence_*, wind.seed, sim.*, cable
youngs_modulus/damping) are unknown to it.  A truth-only dispersion (sim disturbed, companion nominal)
needs `towcable fly` to accept a separate truth scenario for the sim.
  honoured by the sim (source checked): wind.velocity_mps (wind.speed_mps / wind.from_deg), aircraft.*
    (cd0, induced_drag_k, mass_kg via JSBSim properties), cable.cd_normal / cd_tangential, payload.mass_kg
    / cd / area_m2, initial.* (position, heading, speed: tests/test_campaign_e2e.py reads them back from
    the truth log), wind.turbulence_intensity / turbulence_length_m / seed (sim/wind.py).
    sim.telemetry_latency_s and sim.noise_seed (companion link latency and its seed: sim/cli.py
    set_faults, since efc0cf2), and the other fault-injection keys of SimSettings (telemetry_drop,
    winch_stall_at_s, payload_gps_loss_*, gust_*).
  not yet honoured: sim.noise_position_m, noise_velocity_mps, noise_attitude_deg, noise_tension_N —
    fields of towcable/params.py SimSettings (default 0 = off) that the sim's fault-injection work must
    apply to what it reports over MAVLink (never to its truth log).
  known flight failures these dispersions expose (measured 2026-12-14, params/campaigns/wind.toml):
    wind.turbulence_intensity > 0: the sim does not start ("cannot trim level flight ... with tow force
    [0, 0, 0] N": its first trim sees the turbulent air at the aircraft); sim.telemetry_latency_s >= ~0.07
    s under --lockstep: the companion gets no COMMAND_ACK for DO_SET_MODE GUIDED and exits (code 3).
"""
