"""A small declarative optimal-control-problem container, in the manner of rockit.

A problem is stated with symbols of *one* time point; a transcription (``hermite_simpson.py``, or
``fatrop_hs.py``) turns it into an NLP.  Nothing here knows about collocation.

    ocp = OCP()
    x  = ocp.state("x", lb=…, ub=…, scale=…)         # differential state (CasADi SX scalar)
    u  = ocp.control("u", lb=…, ub=…, scale=…)       # control, interpolated by the transcription
    a  = ocp.algebraic("a", scale=…)                 # point-wise algebraic variable (implicit dynamics)
    p  = ocp.parameter("p", 3)                       # value given at solve time
    ocp.free_time(lb, ub, guess)
    ocp.set_der(x, expr)                             # x' = expr(x, u, a, p)
    ocp.add_alg(expr)                                # expr(x, u, a, p) == 0 at every collocation point
    ocp.add_objective_integral(expr)                 # ∫ expr dt
    ocp.subject_to_path(name, expr, lb, ub, unit=…)  # lb <= expr <= ub at every collocation point
    ocp.subject_to_final(name, expr, lb, ub)         # at t_f (expr of x and p)
    ocp.add_objective_final(expr)                    # + expr(x(t_f), p)   (Mayer term)
    ocp.subject_to_periodic(offsets={"chi": 2π}, exclude=(), controls=True)
                                                     # x(t_f) = x(t0) + offset, u(t_f) = u(t0): one lap
    ocp.objective_per_time()                         # the integral cost divided by t_f (a lap's mean)

The initial state is fixed by the transcription's bounds (``x(t0) = x0`` given at solve time), which is
how eq. (31) is imposed and how a replanning solve changes it without a rebuild; entries of x0 given as
NaN are left free (a periodic problem leaves them all free).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass
class Var:
    name: str
    sym: ca.SX
    lb: float = -np.inf
    ub: float = np.inf
    scale: float = 1.0
    unit: str = ""


@dataclass
class Constraint:
    name: str
    expr: ca.SX
    lb: float
    ub: float
    scale: float = 1.0
    unit: str = ""           # of expr (for messages: "violated by 3.2 m")


@dataclass
class OCP:
    states: list = field(default_factory=list)
    controls: list = field(default_factory=list)
    algebraics: list = field(default_factory=list)
    params: list = field(default_factory=list)
    der: dict = field(default_factory=dict)
    alg: list = field(default_factory=list)
    integrand: ca.SX = None
    integrand_parts: dict = field(default_factory=dict)
    path: list = field(default_factory=list)
    final: list = field(default_factory=list)
    mayer: dict = field(default_factory=dict)        # name -> terminal cost term (expr of x and p)
    T_lb: float = 1.0
    T_ub: float = 1.0
    T_guess: float = 1.0
    periodic: dict = field(default_factory=dict)      # state name -> offset of x(t_f) - x(t0)
    periodic_controls: bool = False                   # u(t_f) = u(t0) as well
    per_time: bool = False                            # integral cost divided by t_f

    # ---- declaration -------------------------------------------------------------------------
    def _var(self, where, name, lb, ub, scale, unit=""):
        v = Var(name, ca.SX.sym(name), float(lb), float(ub), float(scale), unit)
        where.append(v)
        return v.sym

    def state(self, name, lb=-np.inf, ub=np.inf, scale=1.0, unit=""):
        return self._var(self.states, name, lb, ub, scale, unit)

    def control(self, name, lb=-np.inf, ub=np.inf, scale=1.0, unit=""):
        return self._var(self.controls, name, lb, ub, scale, unit)

    def algebraic(self, name, lb=-np.inf, ub=np.inf, scale=1.0, unit=""):
        return self._var(self.algebraics, name, lb, ub, scale, unit)

    def parameter(self, name, size=1):
        s = ca.SX.sym(name, size)
        self.params.append((name, s))
        return s

    def free_time(self, lb, ub, guess):
        self.T_lb, self.T_ub, self.T_guess = float(lb), float(ub), float(guess)

    def set_der(self, x, expr):
        self.der[self._name_of(self.states, x)] = expr

    def add_alg(self, expr, scale=1.0):
        expr = ca.vec(expr)
        scale = np.broadcast_to(np.asarray(scale, float), (expr.numel(),))
        for k in range(expr.numel()):
            self.alg.append(Constraint(f"alg[{k}]", expr[k], 0.0, 0.0, float(scale[k])))

    def add_objective_integral(self, expr, name="J"):
        self.integrand_parts[name] = expr
        self.integrand = expr if self.integrand is None else self.integrand + expr

    def add_objective_final(self, expr, name="terminal"):
        """A terminal (Mayer) cost term, an expression of the states at t_f and the parameters."""
        self.mayer[name] = expr

    def subject_to_path(self, name, expr, lb=-np.inf, ub=np.inf, scale=1.0, unit=""):
        self.path.append(Constraint(name, expr, float(lb), float(ub), float(scale), unit))

    def subject_to_final(self, name, expr, lb=0.0, ub=0.0, scale=1.0, unit=""):
        self.final.append(Constraint(name, expr, float(lb), float(ub), float(scale), unit))

    def param_index(self, name):
        """Slice of parameter ``name`` in the parameter vector p (declaration order)."""
        o = 0
        for n, s in self.params:
            if n == name:
                return slice(o, o + s.numel())
            o += s.numel()
        raise KeyError(f"no parameter {name!r}")

    def subject_to_periodic(self, offsets=None, exclude=(), controls=True):
        """Periodic boundary: x(t_f) = x(t0) + offsets.get(name, 0) for every state not in ``exclude``
        (an offset such as 2π closes a lap of a heading), and u(t_f) = u(t0) when ``controls``."""
        names = [v.name for v in self.states]
        unknown = set(offsets or {}) - set(names) | set(exclude) - set(names)
        if unknown:
            raise KeyError(f"not declared states: {sorted(unknown)}")
        self.periodic = {n: float((offsets or {}).get(n, 0.0)) for n in names if n not in exclude}
        self.periodic_controls = bool(controls)

    def objective_per_time(self):
        """Divide the integral cost by t_f: the mean cost rate, as a periodic problem of free period needs
        (the plain integral would favour the shortest lap).  Mayer terms are not divided."""
        self.per_time = True

    # ---- helpers for transcriptions ----------------------------------------------------------
    @staticmethod
    def _name_of(vars_, sym):
        for v in vars_:
            if ca.is_equal(v.sym, sym):
                return v.name
        raise KeyError("not a declared variable")

    def vec(self, vars_):
        return ca.vertcat(*[v.sym for v in vars_]) if vars_ else ca.SX(0, 1)

    @property
    def x(self):
        return self.vec(self.states)

    @property
    def u(self):
        return self.vec(self.controls)

    @property
    def z(self):
        return self.vec(self.algebraics)

    @property
    def p(self):
        return ca.vertcat(*[s for _, s in self.params]) if self.params else ca.SX(0, 1)

    def xdot(self):
        missing = [v.name for v in self.states if v.name not in self.der]
        if missing:
            raise ValueError(f"no set_der for states {missing}")
        return ca.vertcat(*[self.der[v.name] for v in self.states])

    @staticmethod
    def bounds(vars_):
        return (np.array([v.lb for v in vars_]), np.array([v.ub for v in vars_]),
                np.array([v.scale for v in vars_]))
