"""towcable companion: the planner's model (its *belief* of the world), the optimal tip-guidance
planner, and the process that flies the plan over MAVLink."""
