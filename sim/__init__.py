"""towcable SITL vehicle: a JSBSim aircraft, a lumped-mass elastic cable with winch and payload,
terrain and wind (the *truth* world), and a vehicle-side MAVLink endpoint.

One file per simulated device (``aircraft``, ``autopilot``, ``winch``, ``cable``, ``wind``,
``ground``, ``sensors``), stepped by ``vehicle.py``; a device too big for one file keeps its parts
beside it (``aircraft_trim``; ``cable_air``, ``cable_ground``, ``cable_integrator``, ``cable_payout``,
``cable_equilibrium``); the vehicle's command handlers are ``winch_commands`` and ``hold_commands``;
``cli.py`` runs the loop with ``clock.py``;
``mavlink_endpoint.py`` and its ``mavlink_*`` parts serve the vehicle over MAVLink (docs/protocol.md).
"""
