"""Shared, world-independent pieces of towcable: the parameter loader, the frame convention, physical
constants (``constants``), the flight-mode numbers (``modes``), ISA, terrain file I/O and MAVLink
signing.  Both the companion and the sim import these; neither imports the other."""
