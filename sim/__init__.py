"""towcable SITL vehicle: a JSBSim aircraft, a lumped-mass elastic cable with winch and payload,
terrain and wind (the *truth* world), and a vehicle-side MAVLink endpoint.

One file per simulated device (``aircraft``, ``autopilot``, ``winch``, ``cable``, ``wind``,
``ground``, ``sensors``), stepped by ``vehicle.py``; ``cli.py`` runs the loop with ``clock.py``;
``mavlink_endpoint.py`` and its ``mavlink_*`` parts serve the vehicle over MAVLink (docs/protocol.md).
"""
