"""The flight: plan from the estimate, fly it in GUIDED, replan in flight, end the manoeuvre.

Where to look (one owner each; docs/flight.md has the design, the threads, the timing and the
fault table):

    supervisor.py     ``Flight``: the phases INIT -> PLAN -> TRACK -> EXIT -> LOITER and the reactions
                      to faults (main thread)
    start.py          the PLAN phase: the streamer's lag, GUIDED in steady tow, the first plan installed
    tick_checks.py    the detectors that work on estimates, on every setpoint tick (streamer's thread)
    faults.py         the fault detectors (winch stall, payload loss, telemetry loss, vehicle restart,
                      left GUIDED, pull-out floor)
    laws.py           the setpoint laws: where a setpoint (attitude + winch rate) is computed —
                      SteadyTow, FollowPlan with its PlanWinch, ExitManoeuvre, Hold
    streamer.py       the setpoint thread: ticks on the vehicle clock, lockstep nudge, send, record
    replanner.py      the first plan and the replan grid: where a replan is scheduled and solved
    schedule.py       the installed plans, the rendezvous time and the lockstep gates, behind one lock:
                      the only plan state the threads share
    plan_table.py     ``PlanTable``: a plan sampled on absolute sim time
    vehicle_setup.py  LS_GRACE / LS_PERIOD under lockstep, the vehicle's pitch limits
    record.py         ``FlightRecord``: what the flight did (companion/report.py writes it)

Clock: everything is scheduled on the vehicle's clock (``Link.t_sim``, sim time from the telemetry
time stamps), so the flight is the same at any ``--speed``; only the telemetry-loss watchdog and the
lockstep gates use wall time.  Settings: the scenario's ``[companion]`` section
(towcable/params.py ``Companion``); runtime switches: ``FlightOptions``.
"""
from .plan_table import PlanTable
from .record import FlightRecord
from .replanner import straight_prediction
from .supervisor import Flight, FlightOptions, companion_terrain

__all__ = ["Flight", "FlightOptions", "FlightRecord", "PlanTable", "straight_prediction", "companion_terrain"]
