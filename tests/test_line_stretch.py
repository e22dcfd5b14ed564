"""The line's stretch as the companion's aim sees it (companion/model/stretch.py) against physics:

* analytic: a line hanging in vacuum from a tow point in steady flight: the model's rigid links (eq 23's
  lumped masses) stretch by sum_j l_j T_j / EA straight down, T_j the weight below link j; the continuous
  line by (m_p L + m_c L / 2) g / EA; the two within the lumping's 4 %;
* an independent formulation: the sim's elastic lumped-mass line (sim/cable.py, 20 segments) settled in
  steady tow at the paper's trim, once with the cable's E and once 1000 times stiffer: the difference of
  its tips is the stretch, which LineStretch.tip_offset at the model's trim must give to 25 % in norm
  and its height to 50 % (2 rigid links against 20 elastic segments: the tension and the line's
  direction are distributed differently);
* the shift along a plan is the end's offset minus the start's (a plan with rising tension: the tip
  lower), and a slack link stretches by nothing."""
import dataclasses

import numpy as np
import pytest

from companion.model import build
from companion.model.equilibrium import trim
from companion.model.stretch import LineStretch
from sim.cable import TowCable
from towcable.constants import G0
from towcable.frames import ned_to_paper, paper_to_ned

STIFF = 1000.0


def _vacuum(paper_scenario):
    return dataclasses.replace(paper_scenario, atmosphere=dataclasses.replace(paper_scenario.atmosphere, model="vacuum"))


def _sim_tip(scn, model, eq, E):
    """The sim line's tip [m, paper frame] settled under the trimmed aircraft, Young's modulus E [Pa]."""
    cable = dataclasses.replace(scn.cable, youngs_modulus_Pa=E)
    c = TowCable(cable, scn.payload, scn.atmosphere, 20, sum(scn.initial.link_lengths_m), 45.0)
    ix, z = model.index, eq.zeta
    V, gam, chi = z[ix["V"]], z[ix["gamma"]], z[ix["chi"]]
    v_paper = V * np.array([np.cos(gam) * np.cos(chi), np.cos(gam) * np.sin(chi), np.sin(gam)])
    p_paper = np.array([z[ix["x"]], z[ix["y"]], z[ix["z"]]])
    c.settle(paper_to_ned(p_paper), paper_to_ned(v_paper))
    return ned_to_paper(c.tip_pos_ned)


def test_a_line_hanging_in_vacuum_stretches_by_the_weight_below_each_link(paper_scenario):
    scn = _vacuum(paper_scenario)
    m = build(scn)
    eq = trim(m, 50.0, 500.0, 10.0, check_limits=False)
    for k in m.index["theta"] + m.index["phi"]:      # in vacuum the line hangs straight down (the trim's
        eq.zeta[k] = 0.0                              # angles are then defined only modulo pi)
    ls = LineStretch.of_cable(m, scn.cable)
    s = ls.tip_offset(eq.zeta, eq.u, [0.0, 0.0, 0.0])
    ea = scn.cable.axial_stiffness_N
    L = sum(scn.initial.link_lengths_m)
    m_c = scn.cable.mass_per_length_kgpm * L
    m_p = scn.payload.mass_kg
    lumped = (300.0 * (m_p + m_c) + 300.0 * (m_p + m_c / 2)) * G0 / ea
    continuous = (m_p * L + m_c * L / 2) * G0 / ea
    assert np.hypot(s[0], s[1]) < 1e-6 * abs(s[2])              # straight down
    assert -s[2] == pytest.approx(lumped, rel=1e-6)
    assert -s[2] == pytest.approx(continuous, rel=0.04)
    E = scn.cable.youngs_modulus_Pa
    sim = _sim_tip(scn, m, eq, E) - _sim_tip(scn, m, eq, STIFF * E)
    assert -sim[2] == pytest.approx(continuous * (1 - 1 / STIFF), rel=2e-3)


def test_the_stretch_matches_the_sims_elastic_line_in_steady_tow(paper_scenario, paper_model):
    scn, m = paper_scenario, paper_model
    eq = trim(m, 50.0, 500.0, 10.0)
    s = LineStretch.of_cable(m, scn.cable).tip_offset(eq.zeta, eq.u, scn.wind.velocity_mps)
    E = scn.cable.youngs_modulus_Pa
    sim = _sim_tip(scn, m, eq, E) - _sim_tip(scn, m, eq, STIFF * E)
    sim /= 1 - 1 / STIFF
    print(f"stretch: model {np.round(s, 3)} m, sim {np.round(sim, 3)} m")
    # measured: model (-1.86, -0.33, -1.49) m, sim (-2.13, -0.38, -1.04) m: 22 % apart in norm, the
    # model's stretch the steeper (its lower link carries the payload's direction over 300 m)
    assert np.linalg.norm(sim) > 1.0                              # ~2.4 m: a test that can fail
    assert np.linalg.norm(s - sim) <= 0.25 * np.linalg.norm(sim)
    assert s[2] < 0 and sim[2] < 0 and abs(s[2] - sim[2]) <= 0.5 * abs(sim[2])


class _Plan:
    """Two states of a plan: 'now' at t = 0, the end at t = 1."""

    def __init__(self, zeta0, u0, zeta1, u1):
        self.t_end = 1.0
        self._ends = ((zeta0, u0), (zeta1, u1))

    def eval(self, t):
        return self._ends[1] if t >= 1.0 else self._ends[0]


class _Model:
    """Vertical links (theta = phi = 0) whose tensions are the state's last entries."""
    index = {"l1": 0, "theta": [1, 2], "phi": [3, 4]}
    lower_lengths = [300.0]

    @staticmethod
    def tensions_w(zeta, u, wind):
        import casadi as ca
        return ca.DM(list(zeta[5:7]))


def test_the_shift_along_a_plan_is_the_change_of_the_stretch_and_slack_links_do_not_stretch():
    ls = LineStretch(_Model(), 5.0e5)
    now = np.array([300.0, 0, 0, 0, 0, 1500.0, 1400.0])
    end = np.array([300.0, 0, 0, 0, 0, 2500.0, 2300.0])
    shift = ls.shift(_Plan(now, None, end, None), 0.0, [0, 0, 0])
    assert shift == pytest.approx([0.0, 0.0, -(300.0 * 1000.0 + 300.0 * 900.0) / 5.0e5], abs=1e-12)
    slack = np.array([300.0, 0, 0, 0, 0, -200.0, 1400.0])
    assert ls.tip_offset(slack, None, [0, 0, 0])[2] == pytest.approx(-300.0 * 1400.0 / 5.0e5)
    with pytest.raises(ValueError):
        LineStretch(_Model(), 0.0)
