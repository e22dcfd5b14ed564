"""Latency compensation (issue 13 item 4): the TIMESYNC latency estimate (companion/latency.py), the
estimate predicted to a setpoint's tick (companion/flight/prediction.py).

The latency samples are real pymavlink TIMESYNC messages; the prediction is checked against the
model's own motion integrated by scipy's DOP853 (an independent integrator) and, in steady tow,
against the analytic translation of an equilibrium."""
import dataclasses
import math
import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.estimator import Estimate  # noqa: E402
from companion.latency import LinkLatency  # noqa: E402

VEH = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def _rt(m, link=VEH):
    return link.decode(bytearray(m.pack(link)))


class _Link:
    def __init__(self, t=None):
        self.t_sim = t
        self.sent = []

    def send_timesync(self, ts1):
        self.sent.append(ts1)


def _answer(ts1, vehicle_t, link=VEH):
    return _rt(mavlink.MAVLink_timesync_message(int(round(vehicle_t * 1e9)), ts1), link)


def test_requests_every_period_of_vehicle_time():
    link = _Link()
    lat = LinkLatency(link, period_s=0.25)
    assert not lat.poll() and link.sent == []           # no vehicle clock yet
    for k in range(100):                                 # 2 s of vehicle time at 50 Hz
        link.t_sim = 10.0 + 0.02 * k
        lat.poll()
    assert len(link.sent) == 8
    assert np.allclose(np.diff(link.sent) * 1e-9, 0.26, atol=0.011)
    assert link.sent[0] == 10_000_000_000


def test_estimate_is_the_smallest_recent_sample_and_foreign_answers_are_ignored():
    link = _Link(5.0)
    lat = LinkLatency(link, period_s=0.1, window=4)
    assert lat.estimate_s == 0.0 and lat.vehicle_now() == 5.0
    delays = [0.13, 0.10, 0.12, 0.16, 0.11, 0.14]
    for k, d in enumerate(delays):
        link.t_sim = 5.0 + 0.1 * k
        lat.poll()
        ts1 = link.sent[-1]
        assert lat.feed(_answer(ts1, ts1 * 1e-9 + d)) == pytest.approx(d, abs=1e-9)
        assert lat.estimate_s == pytest.approx(min(delays[max(0, k - 3):k + 1]), abs=1e-9)
    assert lat.vehicle_now() == pytest.approx(link.t_sim + 0.11)
    n = len(lat.samples)
    assert lat.feed(_answer(123456, 9.0)) is None                       # not our request
    assert lat.feed(_answer(link.sent[-1], 99.0)) is None              # answered twice: gone
    assert lat.feed(_answer(link.sent[-1], 6.0, GCS)) is None          # not the vehicle
    assert lat.feed(_rt(mavlink.MAVLink_timesync_message(0, link.sent[-1]))) is None   # a request
    link.t_sim += 1.0
    lat.poll()
    assert lat.feed(_answer(link.sent[-1], link.t_sim + 3.0)) is None  # beyond max_s
    link.t_sim += 1.0
    lat.poll()
    assert lat.feed(_answer(link.sent[-1], link.t_sim - 0.5)) is None  # negative: a restarted vehicle
    assert len(lat.samples) == n
    s = lat.summary()
    assert s["answers"] == n and s["min_s"] == pytest.approx(0.10) and s["max_s"] == pytest.approx(0.16)


# ---------------------------------------------------------------------------------- prediction
@pytest.fixture(scope="module")
def model(paper_model):
    """The paper scenario's model (conftest's ``paper_model``) and its steady tow at 50 m/s, 500 m, 10 deg."""
    from companion.model.equilibrium import trim
    return paper_model, trim(paper_model, 50.0, 500.0, 10.0, (-2000.0, -200.0))


class _Plan:
    def __init__(self, u):
        self.u = u

    def eval(self, t):
        return None, self.u(t)


class _Schedule:
    def __init__(self, plan=None):
        self.plan = plan

    def active(self, t):
        return self.plan


def _estimate(m, t, z, tip=None):
    model_tip = np.asarray(m.tip(z)).ravel()
    tip = model_tip if tip is None else tip
    return Estimate(t=t, zeta=np.array(z, float), tip=tip, nodes=np.zeros((3, m.n + 1)), beta=0.0,
                    tension_N=0.0, stretch_m=0.0, zeta_model=np.array(z, float), tip_bias=tip - model_tip,
                    tip_bias_slow=tip - model_tip, wind=np.zeros(3))


def test_prediction_follows_the_model_through_a_manoeuvre(model):
    """From the state at t_e of a manoeuvre (DOP853 at 1e-10), predicted 0.1 and 0.25 s on with the
    plan's controls: on the manoeuvre's state within 1 mm / 1e-4 rad (the estimate as is is off by
    metres: the aircraft flies 5-12 m in that time)."""
    from companion.flight.prediction import StatePrediction
    m, eq = model

    def u(t):
        return np.array([1.5 * math.cos(1.2 * t), eq.eta + 0.05 * math.sin(t), 0.03 * math.sin(t),
                         0.1 * math.cos(0.7 * t)])
    sol = solve_ivp(lambda t, z: np.asarray(m.f(z, u(t))).ravel(), (0.0, 4.0), eq.zeta, method="DOP853",
                    rtol=1e-10, atol=1e-10, dense_output=True)
    pred = StatePrediction(m, _Schedule(_Plan(u)), lambda t: eq.eta)
    ix = m.index
    for t_e, lag in ((1.9, 0.1), (2.5, 0.25), (3.0, 0.25)):
        est = _estimate(m, t_e, sol.sol(t_e))
        p = pred(est, t_e + lag, with_plan=True)
        z_true = sol.sol(t_e + lag)
        assert p.t == pytest.approx(t_e + lag) and p.extra["predicted_s"] == pytest.approx(lag)
        pos = [ix["x"], ix["y"], ix["z"]]
        assert np.linalg.norm(p.zeta[pos] - z_true[pos]) < 1e-3
        for k in ("V", "l1", "l1dot"):
            assert abs(p.zeta[ix[k]] - z_true[ix[k]]) < 1e-3
        for k in ("gamma", "chi", "alpha", "mu"):
            assert abs(p.zeta[ix[k]] - z_true[ix[k]]) < 1e-4
        assert np.linalg.norm(p.tip - np.asarray(m.tip(z_true)).ravel()) < 1e-3
        assert np.linalg.norm(est.zeta[pos] - z_true[pos]) > 4.0          # what the law had before


def test_prediction_of_a_steady_tow_is_a_translation(model):
    """An equilibrium, held controls: the state is the same but for the position, which moves by
    V dt along the track; the tip (with its bias) moves with it."""
    from companion.flight.prediction import StatePrediction
    m, eq = model
    ix = m.index
    pred = StatePrediction(m, _Schedule(None), lambda t: float(eq.eta))
    bias = np.array([3.0, -1.0, 8.0])
    z = np.asarray(eq.zeta, float)
    est = _estimate(m, 7.0, z, tip=np.asarray(m.tip(z)).ravel() + bias)
    dt = 0.3
    p = pred(est, 7.0 + dt)
    chi = z[ix["chi"]]
    step = z[ix["V"]] * dt * np.array([math.cos(chi), math.sin(chi), 0.0])
    pos = [ix["x"], ix["y"], ix["z"]]
    assert np.allclose(p.zeta[pos] - z[pos], step, atol=2e-3)
    rest = [i for i in range(m.nx) if i not in pos]
    assert np.allclose(p.zeta[rest], z[rest], atol=2e-4)
    assert np.allclose(p.tip - est.tip, step, atol=5e-3)
    assert np.allclose(p.tip_bias, bias)
    # no prediction backwards, nor beyond max_s
    assert pred(est, 6.9) is est and pred(est, 7.0 + 1.5) is est and pred(None, 1.0) is None


def test_wait_first_polls_until_an_answer_or_the_timeout():
    class Answering(_Link):
        lat = None

        def send_timesync(self, ts1):
            super().send_timesync(ts1)
            if len(self.sent) >= 3:            # the first two requests are lost
                self.lat.feed(_answer(ts1, ts1 * 1e-9 + 0.07))
    link = Answering(2.0)
    lat = Answering.lat = LinkLatency(link, period_s=0.0)
    assert lat.wait_first(5.0) and lat.estimate_s == pytest.approx(0.07) and len(link.sent) == 3
    silent = LinkLatency(_Link(2.0), period_s=0.0)
    assert not silent.wait_first(0.1) and silent.estimate_s == 0.0


@pytest.mark.parametrize("true_s, whole", [(0.0, 0), (0.1, 5), (0.25, 13), (0.11, 6), (0.3, 15)])
def test_whole_periods_is_the_same_for_samples_inflated_by_less_than_a_quarter_period(true_s, whole):
    """The streamer's lag is the latency in whole 20 ms periods: the vehicle's clock may advance by a
    few ms while a request travels (and its stamps are rounded to the ms); that inflation must not
    change the count, nor may one just under the true value (ms rounding)."""
    for inflation in (-0.0005, 0.0, 0.001, 0.004):
        link = _Link(3.0)
        lat = LinkLatency(link, period_s=0.05)
        lat.poll(0.01)
        ts1 = link.sent[-1]
        lat.feed(_answer(ts1, ts1 * 1e-9 + max(0.0, true_s + inflation)))
        assert lat.whole_periods(0.02) == whole, inflation
        # enough for the tick due one period after the sim is held: n P + P covers the latency
        assert whole * 0.02 + 0.02 >= true_s + 0.004 or true_s == 0.0


def test_poll_with_its_own_period():
    link = _Link(1.0)
    lat = LinkLatency(link, period_s=0.25)
    for k in range(10):
        link.t_sim = 1.0 + 0.05 * k
        lat.poll(0.05)
    assert len(link.sent) == 10
    lat.poll()
    assert len(link.sent) == 10                          # the instance's 0.25 s: not yet


def test_a_burst_asks_on_each_newer_vehicle_stamp_and_its_smallest_sample_is_the_latency():
    """``burst(n)``: n requests sent from ``feed`` as vehicle messages arrive, each stamped with the
    message's own time (not the newest time seen by another thread's clock, which has aged by a
    wall-time amount); a message with an already-asked stamp, a payload tracker's and a TIMESYNC do
    not ask.  A request stamped with a time_boot_ms rounded up past the vehicle clock (its sample
    just under 0) counts as 0: the smallest of the burst is the latency itself."""
    pay = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    link = _Link(1.0)
    lat = LinkLatency(link, period_s=0.25)
    lat.burst(3)
    frames = [1.0083, 1.0167, 1.025, 1.0333, 1.0417]            # 120 Hz vehicle frames [s]
    for k, t in enumerate(frames):
        ms = int(round(t * 1e3))
        lat.feed(_rt(mavlink.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0)))
        lat.feed(_rt(mavlink.MAVLink_local_position_ned_message(ms, 0, 0, 0, 0, 0, 0)))   # same stamp
        lat.feed(_rt(mavlink.MAVLink_local_position_ned_message(ms + 5, 0, 0, 0, 0, 0, 0), pay))
    assert link.sent == [1_008_000_000, 1_017_000_000, 1_025_000_000] and lat.burst_left == 0
    true_L = 0.1
    for ts1, t in zip(link.sent, frames):               # answered at the vehicle clock t + L
        assert lat.feed(_answer(ts1, t + true_L)) is not None
    assert lat.estimate_s == pytest.approx(true_L - 0.0003, abs=1e-6)
    assert lat.whole_periods(0.02) == 5
    lat2 = LinkLatency(_Link(1.0))
    lat2.burst(1)
    lat2.feed(_rt(mavlink.MAVLink_attitude_message(1017, 0, 0, 0, 0, 0, 0)))
    assert lat2.feed(_answer(lat2.link.sent[0], 1.016667)) == 0.0       # 0.33 ms under: rounding, taken as 0
    lat3 = LinkLatency(_Link(1.0))
    lat3.burst(1)
    lat3.feed(_rt(mavlink.MAVLink_attitude_message(1017, 0, 0, 0, 0, 0, 0)))
    assert lat3.feed(_answer(lat3.link.sent[0], 1.01)) is None           # 7 ms under: not a latency


def test_the_lag_is_counted_from_the_smallest_answer_and_never_on_a_stale_message():
    """issue 12 item 5: the streamer's lag (``whole_periods(P, smallest=True)``) is the smallest answer
    so far, not the rolling window's, which before GUIDED holds mostly polled answers (stamped with the
    newest time seen, aged by wall time: at load ~30 the window's smallest was 0.05 s, the burst's 0);
    and a burst request is not sent on a message the receive thread handled with more of the vehicle's
    bytes already waiting (``_rx_backlog``, companion/link.py: it is late by however far the thread is
    behind, 0.2-0.4 s on a host at load ~35)."""
    link = _Link(1.0)
    lat = LinkLatency(link, period_s=0.02)
    lat.burst(2)
    stale = _rt(mavlink.MAVLink_attitude_message(1008, 0, 0, 0, 0, 0, 0))
    stale._rx_backlog = True
    lat.feed(stale)
    assert link.sent == [] and lat.burst_stale == 1 and lat.burst_left == 2
    for ms in (1017, 1025):
        m = _rt(mavlink.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0))
        m._rx_backlog = False
        lat.feed(m)
    assert link.sent == [1_017_000_000, 1_025_000_000] and lat.burst_left == 0
    for ts1 in link.sent:                                  # answered at once: no latency
        lat.feed(_answer(ts1, ts1 * 1e-9))
    for k in range(16):                                    # polled requests, each answered 60 ms late
        link.t_sim = 1.1 + 0.05 * k
        assert lat.poll()
        lat.feed(_answer(link.sent[-1], link.t_sim + 0.06))
    assert lat.estimate_s == pytest.approx(0.06) and lat.whole_periods(0.02) == 3     # the window: polled only
    assert lat.smallest_s == 0.0 and lat.whole_periods(0.02, smallest=True) == 0
    assert lat.summary()["burst_answers"] == 2 and lat.summary()["burst_stale"] == 1
    assert LinkLatency(_Link(1.0)).whole_periods(0.02, smallest=True) == 0     # no answer at all: 0


def test_link_marks_a_message_handled_with_more_bytes_waiting_behind_it():
    """``Link._handle`` sets ``msg._rx_backlog``: True while more datagrams wait in the socket or more
    bytes in pymavlink's parser buffer (the receive thread is behind the vehicle), else False."""
    import socket
    from types import SimpleNamespace

    from companion.link import Link
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        buffered = [0]
        link = Link("udpout:127.0.0.1:9")
        link.conn = SimpleNamespace(mav=SimpleNamespace(buf_len=lambda: buffered[0]), port=a)

        def handled():
            m = _rt(mavlink.MAVLink_attitude_message(1000, 0, 0, 0, 0, 0, 0))
            link._handle(m, m.get_type())
            return m._rx_backlog
        assert handled() is False and link.t_sim == 1.0
        b.send(b"x")                        # a datagram waiting
        assert handled() is True
        a.recv(16)
        buffered[0] = 12                    # the rest of a datagram still in the parser's buffer
        assert handled() is True
    finally:
        a.close()
        b.close()
