"""towcable SITL vehicle: a JSBSim aircraft, a lumped-mass elastic cable with winch and payload,
terrain and wind (the *truth* world), and a vehicle-side MAVLink endpoint."""
