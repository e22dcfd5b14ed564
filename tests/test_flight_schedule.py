"""The flight's plan schedule (companion/flight/schedule.py) and its plan winch law (laws.py), on
their own: no link, no vehicle.

The schedule is the only plan state the flight's threads share; these tests state its contract:
which plan flies at a sim time, that a replan is refused once a tick at or past its effect time was
claimed (atomically with the claim), that a rendezvous brought forward (an abandoned manoeuvre)
stays forward whatever is installed later, and the lockstep gates."""
import threading
import time

import numpy as np
import pytest

from companion.estimator import state_index
from companion.flight import PlanTable
from companion.flight.laws import Airframe, PlanWinch
from companion.flight.schedule import Schedule
from towcable.params import load_scenario

SCN = load_scenario("params/scenarios/paper.toml")
IX = state_index(2)


def _plan(t0, t1, l1=300.0, l1dot=0.0):
    t = np.linspace(t0, t1, 11)
    Z = np.zeros((t.size, 18))
    Z[:, IX["l1"]] = l1 + l1dot * (t - t0)
    Z[:, IX["l1dot"]] = l1dot
    Z[:, IX["z"]] = 500.0
    return PlanTable(t, Z, np.zeros((t.size, 4)))


def test_active_plan_and_rendezvous():
    s = Schedule()
    assert s.active(0.0) is None and s.t_rdv is None
    a, b, c = _plan(5, 30), _plan(6, 31), _plan(7, 29)
    s.install(5.0, a)
    assert s.active(0.0) is a and s.t_rdv == 30.0           # before any takes effect: the first
    assert s.offer(6.0, b) and s.offer(7.0, c)
    assert s.active(6.5) is b and s.active(7.0) is c and s.t_rdv == 29.0
    assert s.offer(6.5, b)                                   # an earlier effect time drops later plans
    assert s.active(8.0) is b and s.t_rdv == 31.0


def test_late_replan_is_refused_once_its_tick_was_claimed():
    s = Schedule()
    s.install(5.0, _plan(5, 30))
    assert s.admit(6.0, 0.02) and not s.is_late(6.02) and s.is_late(6.0)
    late = _plan(6, 28)
    assert not s.offer(6.0, late)                            # a tick at t_eff is out already
    assert s.active(7.0) is not late and s.t_rdv == 30.0
    assert s.offer(6.02, late) and s.t_rdv == 28.0


def test_brought_forward_rendezvous_survives_later_installs():
    s = Schedule()
    s.install(5.0, _plan(5, 30))
    s.bring_forward(12.0)
    assert s.t_rdv == 12.0
    assert s.offer(13.0, _plan(13, 31))                      # a replan still solving when it was abandoned
    assert s.t_rdv == 12.0
    s.bring_forward(15.0)
    assert s.t_rdv == 12.0


def test_lockstep_gates_hold_then_open():
    s = Schedule(lockstep=True, gate_wall_s=0.2)
    s.install(5.0, _plan(5, 30))
    s.hold_first(2.0)
    assert s.admit(2.02, 0.02) and not s.admit(2.04, 0.02)   # one period past the hold, no more
    s.creep_hold(0.02, 2.5)
    assert s.admit(2.04, 0.02)
    s.release_hold()
    s.arm_gate(6.0)
    assert s.admit(5.98, 0.02)
    w0 = time.monotonic()
    assert not s.admit(6.0, 0.02, w0) and s.gate_holding()
    assert not s.admit(6.0, 0.02, w0 + 0.1)
    assert s.admit(6.0, 0.02, w0 + 0.25)                     # gate_wall_s passed: flies on
    s.arm_gate(7.0)
    assert not s.admit(7.0, 0.02)
    done = threading.Event()

    def waiter():
        s.wait(5.0)
        done.set()
    th = threading.Thread(target=waiter)
    th.start()
    time.sleep(0.05)
    s.arm_gate(None)                                         # decided: the waiting streamer wakes at once
    th.join(2.0)
    assert done.is_set() and s.admit(7.0, 0.02) and not s.gate_holding()
    real_time = Schedule(lockstep=False)
    real_time.arm_gate(6.0)
    assert real_time.admit(6.0, 0.02)                        # no gates without lockstep


def test_first_plan_hold_keeps_the_sim_waiting_however_long_the_solve():
    """Under lockstep the sim runs on after LS_GRACE without a newer setpoint: the first-plan hold lets
    one tick go per half gate_wall_s of wall time (one period of sim time), then holds again."""
    s = Schedule(lockstep=True, gate_wall_s=0.2)
    s.hold_first(2.0)
    w0 = 1000.0
    assert s.admit(2.02, 0.02, w0)
    assert not s.admit(2.04, 0.02, w0) and not s.admit(2.04, 0.02, w0 + 0.09)
    assert s.admit(2.04, 0.02, w0 + 0.11)                    # held 0.1 s of wall: this one tick goes
    assert not s.admit(2.06, 0.02, w0 + 0.12) and not s.admit(2.06, 0.02, w0 + 0.2)
    assert s.admit(2.06, 0.02, w0 + 0.23)
    assert not s.admit(2.10, 0.02, w0 + 0.24) and not s.admit(2.10, 0.02, w0 + 0.5)   # never more than one
    s.release_hold()
    assert s.admit(2.10, 0.02, w0 + 0.5)


class _Est:
    def __init__(self, l1):
        self.zeta = np.zeros(18)
        self.zeta[IX["l1"]] = l1
        self.zeta_model = None
        self.tip_bias = None


def test_plan_winch_feedback_pre_reel_and_limit():
    s = Schedule()
    s.install(5.0, _plan(5, 30, l1=300.0, l1dot=2.0))
    cfg = SCN.companion
    w = PlanWinch(Airframe(SCN, IX), cfg, s, SCN.target.position_m, [300.0], None, SCN)
    plan = s.active(10.0)
    l1_plan = 300.0 + 2.0 * 5.0
    assert w.rate(10.0, plan, None) == pytest.approx(2.0)
    assert w.rate(10.0, plan, _Est(l1_plan - 4.0)) == pytest.approx(2.0 + cfg.winch_gain * 4.0)
    assert w.rate(10.0, plan, _Est(l1_plan - 100.0)) == SCN.winch.rate_max_mps       # clipped
    t = 30.0 - 0.5 * cfg.pre_reel_s
    assert w.rate(t, plan, _Est(300.0 + 2.0 * 25.0)) == -SCN.winch.rate_max_mps    # reel in before the rendezvous


def test_flight_terrain_is_the_companions_and_a_bad_one_fails_at_start(tmp_path):
    """The flight's safety checks (pull-out floor, tip-winch clearance) use the companion's SVD terrain
    (companion/terrain.py); a missing or unreadable grid is a one-line error when the flight is made,
    not a check silently switched off."""
    import dataclasses
    from companion.estimator import Estimator
    from companion.flight import Flight
    from companion.terrain import SVDTerrain
    from towcable.errors import UserError
    fl = Flight(None, Estimator(2, [300.0]), None, SCN)
    assert isinstance(fl.terrain, SVDTerrain)
    x, y = -1000.0, 0.0
    assert float(fl.terrain.height(x, y)) == pytest.approx(float(SVDTerrain.from_asc(SCN.terrain_path).height(x, y)))
    bad = tmp_path / "bad.asc"
    bad.write_text("ncols 4\nnrows 4\nnot a grid\n")
    for path in (tmp_path / "missing.asc", bad):
        with pytest.raises(UserError) as exc:
            Flight(None, Estimator(2, [300.0]), None, dataclasses.replace(SCN, terrain_path=path))
        assert "\n" not in str(exc.value) and str(path) in str(exc.value)
