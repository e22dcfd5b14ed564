"""Shared, world-independent pieces of towcable: the parameter loader, the frame convention and
terrain file I/O.  Both the companion and the sim import these; neither imports the other."""
