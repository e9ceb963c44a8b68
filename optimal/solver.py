"""The reference optimum by inverse dynamics and SQP (SPEC section 7; Lu & Pierson 1995, Sec. IV).

:func:`solve` minimizes J of Eq. (16) over the altitude profile z(x) (a clamped cubic spline with
the boundary conditions built in, :mod:`optimal.spline`) and the throttle schedule eta(x), with
alpha, V, t and J following by inverse dynamics (:mod:`optimal.inverse_dynamics`), by scipy's
SLSQP (min-time in curvature-scaled variables, :meth:`_Problem.curvature_scaling`; every run
also stops on stagnation of the feasible objective, :class:`_Stagnation`). Gradients are
forward differences of the compiled kernel, all parameters at once in one parallel batch call
(:func:`optimal.inverse_dynamics.fly_batch`); at a few microseconds per integration step a full
Jacobian costs a few milliseconds.

Constraints of the nonlinear program, all on the integration grid:

- v(Xf) = vf (equality), Eqs. (14), (45); y(Xf) = F(Xf), gamma(0) = gamma0, gamma(Xf) = 0 hold by
  construction;
- alpha_min <= alpha <= alpha_max, Eq. (44), and the load factor n = L / W in [n_min, n_max]
  (SPEC section 2); since n = q S CLa alpha / W both are bounds on alpha, combined by
  :func:`tfenv.aircraft.alpha_limits`;
- v >= 0.2 a0 (the environment's stall limit; keeps infeasible iterates meaningful);
- min-time only: y >= F pointwise (SPEC section 5 allows this in place of (46)-(47)).

Throttle: ``piecewise-linear`` (node values in [0, 1]), ``bang-bang`` (piecewise-constant levels
0/1, the switch points as parameters) or ``auto``: piecewise-linear first, the switching structure
read off its solution (eta crossing 1/2), then bang-bang with that structure warm-started from it;
the bang-bang result is returned with the piecewise-linear one attached
(``result.piecewise_linear``).

Discretization (arguments of :func:`solve`):

- ``node_subdivisions`` (default 2): altitude spline intervals per interval of the terrain's
  shape knots (nodes at those knots and evenly between them);
- ``shape_tolerance_ft`` (default 1 ft): the shape knots (:func:`optimal.spline.shape_knots`),
  the fewest terrain knots whose clamped spline reproduces the ground within this many feet, so
  the node grid follows the terrain's shape, not its CSV's resolution (the paper and generated
  terrains keep every knot);
- ``departure_nodes`` (default 20; 0 turns it off): evenly spaced altitude nodes in the
  departure zone [0, :func:`departure_zone_ft`] when the start is off F (y0 != F(0)): there the
  optimum closes the gap with alpha at its bounds, far faster than the subdivision nodes
  resolve; the integration step there is a quarter of their spacing; the terrain knots stay
  nodes;
- ``throttle_nodes`` (default 16): nodes of the piecewise-linear throttle, evenly spaced in x;
- ``step_ft`` (default 200 ft): the NLP's RK4 step along x (J converged to ~1e-8 relative);
- ``output_step_ft`` (default 25 ft): the fine output grid; the reported J and arrays are
  integrated on it.

The statement comes first (:func:`_state_problem`: the arguments checked, the NLP's nodes,
grids, scales and pricing), then the stages (:func:`_piecewise_linear_stage`, the bang-bang
run), then the result: each SLSQP answer is flown on the fine grid (:func:`_trajectory`), its
theorem checks (:func:`_theorem_checks`) and feasibility (:func:`_feasibility_problems`) are
taken, :func:`optimal.verify.resimulate` measures its re-simulation, and the judge
(:func:`judge_resimulation`, :func:`_verdict`) rules against the :class:`Tolerances`:
``status``, ``stop_reason`` and, for people, ``message``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

from optimal.inverse_dynamics import (
    N_RECORD,
    R_ALPHA,
    R_ALPHA_HI,
    R_ALPHA_LO,
    R_BRAKE,
    R_CHATTER_HIGH,
    R_D,
    R_ETA,
    R_GAMMA,
    R_J,
    R_T,
    R_V,
    R_Z,
    fly_batch,
    fly_path,
    integration_grid,
)
from optimal.result import (
    STATUS_DISAGREES,
    STATUS_INFEASIBLE,
    STATUS_NOT_CONVERGED,
    STATUS_OPTIMAL,
    STOP_CONVERGED,
    STOP_NOT_CONVERGED,
    STOP_STALLED,
    OptimalResult,
)
from optimal.spline import END_SLOPE_LENGTH_FT, SHAPE_TOLERANCE_FT, DeviationSpline, node_grid, shape_knots
from optimal.verify import resimulate
from tfenv.aircraft import aero_forces
from tfenv.cost import CostModel, terminal_penalty, validate_length_scale, validate_phi
from tfenv.scenarios import Scenario, get_scenario

__all__ = ["solve", "OBJECTIVES", "THROTTLE_MODES", "TERMINAL_MODES", "Tolerances", "judge_resimulation",
           "detect_switching", "departure_zone_ft"]

OBJECTIVES = ("tf", "min-time", "ptf")
THROTTLE_MODES = ("auto", "piecewise-linear", "bang-bang")
#: ``env``: the optimum over the environment's terminal set, min J + P_f with the terminal
#: speed, flight-path angle and altitude free and priced by :func:`tfenv.cost.terminal_penalty`
#: (the yardstick of every score); ``exact``: the paper's terminal conditions (14), (45) as
#: equalities (``tfbench paper``).
TERMINAL_MODES = ("env", "exact")

_DEG = 180.0 / math.pi
# Scales of the NLP's constraint rows (to make one unit of violation comparable).
_ALPHA_SCALE = 10.0  # per rad
_SPEED_SCALE_FPS = 100.0
_DEVIATION_SCALE_FT = 10.0
_FINAL_SPEED_SCALE_FPS = 10.0
_STALL_MACH = 0.2  # the environment's stall limit [-]
_SPEED_CONSTRAINT_STRIDE = 4  # the speed floor is checked on every 4th grid point
_FD_STEP = 1e-7  # forward-difference step in scaled parameters
_OBJECTIVE_SCALE_FLOOR = 1e-3  # the objective row is J / max(|J(p0)|, this) [s]
_SWITCH_BISECTIONS = 30  # bisection steps of the initial switch point that meets vf
_UNREACHABLE_MAXITER = 30  # SQP iterations when vf looks out of reach
_END_SLOPE_BOUND = 1.0  # terminal="env": bound on the offset of the end slope d'(Xf) [-]
_SWITCH_ORDER_SCALE = 100.0  # scale of the rows s_k+1 - s_k >= 0 (switch points in [0, 1] of Xf)
_DEVIATION_BOUND_FT = 5000.0  # bound on |d| at the nodes (min-time: 0 <= d) [ft]
# the unit of the deviation parameters: min(ell, this) (min-time: this) [ft]
_DEVIATION_UNIT_FT = 100.0
_UNREACHABLE_SHARE = 0.05  # full throttle short of vf by more than this share: vf out of reach
_MIN_PIECE_SHARE = 0.01  # throttle pieces shorter than this share of Xf merge into neighbours
# the initial path joins F by a cosine taper over min(_TAPER_MAX_FT, _TAPER_SHARE Xf)
_TAPER_MAX_FT = 15_000.0
_TAPER_SHARE = 0.3
# Min-time is solved in curvature-scaled variables (_Problem.curvature_scaling). SLSQP starts
# from an identity Hessian; the time's curvature in the deviation parameters (100 ft units) is
# ~1e-3 of t_f while in the switch point it is ~1, so unscaled the BFGS update needs hundreds of
# iterations (paper-1: 400, not converged). The previous fix, a fixed objective gain of 3000,
# was tuned on paper-1 and failed on paper-3. TF/PTF need none: the deviation term dominates.
_CURVATURE_STEP = 1e-3  # second-difference step of curvature_scaling, in scaled parameters
_CURVATURE_FLOOR = 1e-4  # curvatures below this share of the largest count as this share
_SCALE_MIN, _SCALE_MAX = 1e-3, 1e3  # range of the diagonal parameter scaling
_STALL_FEASIBILITY = 1e-4  # constraint violation of a feasible iterate (scaled rows)
_STALL_RTOL = 1e-6  # relative objective improvement ...
_STALL_WINDOW = 10  # ... over this many iterations below which SLSQP is stopped (_Stagnation)
_STRUCTURE_FTOL = 1e-7  # ftol of the piecewise-linear stage of "auto" (it only finds the structure)
_STRUCTURE_STALL_RTOL = 1e-5  # and its stagnation tolerance (paper-1 min-time: 96 -> ~30 its)


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """Acceptance tolerances of a solution (public units); ``solve(tolerances=...)`` takes one.

    A result has ``success=True`` only if SLSQP converged and every one of these holds.
    """

    final_speed_fps: float = 0.5  # |v(Xf) - vf| on the fine grid [ft/s]
    alpha_deg: float = 0.02  # largest excursion of alpha beyond its admissible interval [deg]
    min_deviation_ft: float = 0.5  # min-time: the largest y < F [ft]
    # terminal="env": the arrival may miss each terminal condition by at most this many of the
    # environment's tolerances (beyond, the penalty says the terminal set is out of reach)
    terminal_box_factor: float = 2.0
    # re-simulation in time through tfenv.dynamics.rk4_step with the found alpha(t), eta(t)
    resim_altitude_gap_ft: float = 3.0  # largest |y_sim(x) - z(x)| [ft]
    resim_final_speed_fps: float = 3.0  # |v_sim(Xf) - vf| [ft/s]
    resim_final_flight_path_deg: float = 0.2  # |gamma_sim(Xf)| [deg]
    resim_time_of_flight_s: float = 0.05  # |t_sim(Xf) - t_f| [s]


def judge_resimulation(measured: dict, tol: Tolerances) -> dict:
    """The re-simulation's measurements (:func:`optimal.verify.resimulate`) judged against
    ``tol``: a copy with ``tolerances``, ``agrees`` and, if not, ``disagreement``."""
    out = dict(measured)
    out["tolerances"] = {
        "altitude_gap_ft": tol.resim_altitude_gap_ft,
        "final_speed_fps": tol.resim_final_speed_fps,
        "final_flight_path_deg": tol.resim_final_flight_path_deg,
        "time_of_flight_s": tol.resim_time_of_flight_s,
    }
    reasons = []
    if not out["arrived"]:
        reasons.append(f"the simulated flight did not reach Xf (stopped at x = "
                       f"{out['stopped_at_ft']:,.0f} ft)")
    if out["max_altitude_gap_ft"] > tol.resim_altitude_gap_ft:
        reasons.append(f"altitude gap {out['max_altitude_gap_ft']:.2f} ft")
    if abs(out["terminal_speed_error_fps"]) > tol.resim_final_speed_fps:
        reasons.append(f"final speed error {out['terminal_speed_error_fps']:.2f} ft/s")
    if abs(out["terminal_flight_path_deg"]) > tol.resim_final_flight_path_deg:
        reasons.append(f"final flight-path angle {out['terminal_flight_path_deg']:.3f} deg")
    if abs(out["time_of_flight_gap_s"]) > tol.resim_time_of_flight_s:
        reasons.append(f"time-of-flight gap {out['time_of_flight_gap_s']:.3f} s")
    out["agrees"] = not reasons
    if reasons:
        out["disagreement"] = ", ".join(reasons)
    return out


class _Problem:
    """The nonlinear program for one scenario, objective and throttle parametrization."""

    def __init__(self, scenario: Scenario, phi, ell, min_time, nodes, step_ft, mode,
                 throttle_nodes_ft=None, levels=None, dev_scale_ft=1.0, chatter=False,
                 scaled=False, fine_until_ft=0.0, fine_step_ft=None, terminal_cost=None):
        self.scenario = scenario
        # terminal="env": the packed CostModel whose terminal penalty is added to J
        self.terminal_cost = terminal_cost
        self.free_end = terminal_cost is not None
        self.chatter = 1.0 if chatter else 0.0
        self.ac = scenario.aircraft.arrays()
        self.ta = scenario.terrain.arrays()
        terrain = scenario.terrain
        self.xf = scenario.final_downrange_ft
        self.phi = phi
        self.ell = ell
        self.min_time = min_time
        self.mode = mode
        self.v0 = scenario.initial_speed_fps
        self.vf = scenario.final_speed_fps
        self.vmin = _STALL_MACH * scenario.aircraft.speed_of_sound_fps
        self.spline = DeviationSpline(
            nodes,
            scenario.initial_altitude_ft - float(terrain.reference(0.0)),
            math.tan(math.radians(scenario.initial_flight_path_deg)) - float(terrain.reference(0.0, 1)),
            scenario.final_altitude_ft - float(terrain.reference(self.xf)),
            math.tan(math.radians(scenario.final_flight_path_deg))
            - float(terrain.reference(self.xf, 1)),
            free_end=self.free_end,
        )
        self.a0 = scenario.aircraft.speed_of_sound_fps
        self.yf = scenario.final_altitude_ft
        self.gamma_f = math.radians(scenario.final_flight_path_deg)
        self.step_ft = step_ft
        self.fine_until_ft = float(fine_until_ft)
        self.fine_step_ft = fine_step_ft
        self.xg = integration_grid(self.spline.nodes_ft, step_ft, self.fine_until_ft, fine_step_ft)
        self.dev_scale = dev_scale_ft
        self.n_dev = self.spline.n_free
        if mode == "piecewise-linear":
            self.throttle_nodes = np.asarray(throttle_nodes_ft, dtype=float)
            self.n_thr = self.throttle_nodes.size
        else:
            self.levels = np.asarray(levels, dtype=float)
            self.n_thr = self.levels.size - 1
        self.n = self.n_dev + self.n_thr
        self.j_scale = 1.0
        self.scaled = bool(scaled)
        self.parameter_scale = np.ones(self.n)
        self.n_kernel = 0
        self._cache = {}

    # ------------------------------------------------------------------ parameters
    def pack(self, free_dev_ft, throttle):
        thr = np.asarray(throttle, dtype=float)
        if self.mode != "piecewise-linear":
            thr = thr / self.xf
        return np.concatenate([np.asarray(free_dev_ft, dtype=float) / self.dev_scale, thr])

    def free_dev(self, p):
        return p[: self.n_dev] * self.dev_scale

    def schedule(self, p):
        """(tx, tv) of the throttle for parameters p."""
        thr = p[self.n_dev:]
        if self.mode == "piecewise-linear":
            return self.throttle_nodes.copy(), np.clip(thr, 0.0, 1.0)
        s = np.sort(np.clip(thr, 0.0, 1.0)) * self.xf
        tx = np.concatenate([[0.0], np.repeat(s, 2), [self.xf]])
        tv = np.repeat(self.levels, 2)
        return tx, tv

    def bounds(self):
        big = _DEVIATION_BOUND_FT / self.dev_scale
        lo_dev = 0.0 if self.min_time else -big
        dev = [(lo_dev, big)] * self.n_dev
        if self.free_end:  # the end slope's offset is signed (a slope of +-1 at most)
            slope = _END_SLOPE_BOUND * END_SLOPE_LENGTH_FT / self.dev_scale
            dev[-1] = (-slope, slope)
        return dev + [(0.0, 1.0)] * self.n_thr

    def terminal_penalties(self, scalars, records):
        """P_f of :func:`tfenv.cost.terminal_penalty` per batch row (zeros for ``exact``)."""
        if not self.free_end:
            return np.zeros(scalars.shape[0])
        return np.array([
            terminal_penalty(self.terminal_cost, (scalars[b, 2] - self.vf) / self.a0,
                             records[b, -1, R_GAMMA] - self.gamma_f, records[b, -1, R_Z] - self.yf)
            for b in range(scalars.shape[0])])

    # ------------------------------------------------------------------ evaluation
    def fly(self, p, xg=None):
        """(J, t_f, v(Xf), record) for parameters p on the grid xg (default: the NLP's)."""
        xg = self.xg if xg is None else xg
        coeffs = self.spline.coefficients(self.free_dev(p))
        tx, tv = self.schedule(p)
        record = np.zeros((xg.size, N_RECORD))
        cost, tf, vf = fly_path(self.ac, self.ta, self.spline.nodes_ft, coeffs, tx, tv, self.phi,
                                self.ell, self.v0, xg, record, self.chatter)
        self.n_kernel += 1
        return cost, tf, vf, record

    def _outputs(self, scalars, records, p_batch):
        """Rows [objective, equality, inequalities...] for a batch, shape (B, 2 + m)."""
        alpha = records[..., R_ALPHA]
        priced = scalars[:, 0] + self.terminal_penalties(scalars, records)
        parts = [
            priced[:, None] / self.j_scale,
            (scalars[:, 2:3] - self.vf) / _FINAL_SPEED_SCALE_FPS,
            (alpha - records[..., R_ALPHA_LO]) * _ALPHA_SCALE,
            (records[..., R_ALPHA_HI] - alpha) * _ALPHA_SCALE,
            (records[..., ::_SPEED_CONSTRAINT_STRIDE, R_V] - self.vmin) / _SPEED_SCALE_FPS,
        ]
        if self.min_time:
            parts.append(records[..., R_D] / _DEVIATION_SCALE_FT)
        if self.mode == "bang-bang" and self.n_thr > 1:
            parts.append(np.diff(p_batch[:, self.n_dev:], axis=1) * _SWITCH_ORDER_SCALE)
        return np.concatenate(parts, axis=1)

    def _batch_outputs(self, batch, coeffs=None):
        """Output rows (B, 2 + m) of a batch of parameter vectors, in one parallel kernel call."""
        if coeffs is None:
            coeffs = np.ascontiguousarray([self.spline.coefficients(self.free_dev(q)) for q in batch])
        schedules = [self.schedule(q) for q in batch]
        tx = np.ascontiguousarray([s[0] for s in schedules])
        tv = np.ascontiguousarray([s[1] for s in schedules])
        scalars = np.zeros((batch.shape[0], 3))
        records = np.zeros((batch.shape[0], self.xg.size, N_RECORD))
        fly_batch(self.ac, self.ta, self.spline.nodes_ft, coeffs, tx, tv, self.phi, self.ell,
                  self.v0, self.xg, scalars, records, self.chatter)
        self.n_kernel += batch.shape[0]
        return self._outputs(scalars, records, batch)

    def evaluate(self, p, jacobian):
        p = np.array(p, dtype=float)
        key = (p.tobytes(), jacobian)
        if key in self._cache:
            return self._cache[key]
        if len(self._cache) > 8:
            self._cache.clear()
        if jacobian:
            batch = np.repeat(p[None, :], self.n + 1, axis=0)
            batch[1:] += _FD_STEP * np.eye(self.n)
        else:
            batch = p[None, :]
        base = self.spline.coefficients(self.free_dev(p))
        coeffs = np.repeat(base[None], batch.shape[0], axis=0)
        if jacobian:
            coeffs[1: 1 + self.n_dev] += (_FD_STEP * self.dev_scale) * self.spline.basis
        out = self._batch_outputs(batch, coeffs)
        if jacobian:
            value = (out[0], (out[1:] - out[0]).T / _FD_STEP)
        else:
            value = (out[0], None)
        self._cache[key] = value
        return value

    def curvature_scaling(self, p0):
        """Diagonal parameter scaling D = |H_ii|^(-1/2) from the Lagrangian's curvature at p0.

        H_ii is the second difference of L = f - lambda h (objective and the v(Xf) equality,
        lambda their least-squares multiplier at p0) along each parameter, 3 n path flights in
        one batch. SLSQP starts from an identity Hessian; in the variables u = p / D the
        Lagrangian's diagonal is ~1, so its BFGS update starts on the right scale. The stencil
        is moved inside [0, 1] for the bounded throttle parameters (where the schedule clips).
        """
        n = self.n
        h = _CURVATURE_STEP
        centre = np.repeat(np.asarray(p0, dtype=float)[None], n, axis=0)
        thr = np.arange(self.n_dev, n)
        centre[thr, thr] = np.clip(centre[thr, thr], h, 1.0 - h)
        eye = h * np.eye(n)
        out = self._batch_outputs(np.concatenate([centre - eye, centre, centre + eye]))
        f = out[:, 0].reshape(3, n)
        c = out[:, 1].reshape(3, n)
        _, jac = self.evaluate(p0, True)
        g, a = jac[0], jac[1]
        lam = 0.0 if self.free_end else float(g @ a / max(a @ a, 1e-300))
        curv = np.abs((f[0] - 2 * f[1] + f[2]) - lam * (c[0] - 2 * c[1] + c[2])) / (h * h)
        floor = max(curv.max() * _CURVATURE_FLOOR, 1e-12)
        return np.clip(1.0 / np.sqrt(np.maximum(curv, floor)), _SCALE_MIN, _SCALE_MAX)

    # scipy callbacks
    def objective(self, p):
        return float(self.evaluate(p, False)[0][0])

    # (copies: the optimizer may write into what it is given, and these views share the cache)
    def objective_grad(self, p):
        return self.evaluate(p, True)[1][0].copy()

    def eq(self, p):
        return self.evaluate(p, False)[0][1:2].copy()

    def eq_jac(self, p):
        return self.evaluate(p, True)[1][1:2].copy()

    def ineq(self, p):
        return self.evaluate(p, False)[0][2:].copy()

    def ineq_jac(self, p):
        return self.evaluate(p, True)[1][2:].copy()

    def run_slsqp(self, p0, maxiter, ftol, stall_rtol=None):
        """SLSQP from p0 in the variables u = p / D (:meth:`curvature_scaling` if ``scaled``).

        Besides SLSQP's own test, stops on stagnation (:class:`_Stagnation`) and returns the
        best feasible iterate then.
        """
        if self.free_end:  # J + P_f
            self.j_scale = 1.0
            self._cache.clear()
            self.j_scale = max(abs(self.objective(p0)), _OBJECTIVE_SCALE_FLOOR)
        else:
            self.j_scale = max(abs(self.fly(p0)[0]), _OBJECTIVE_SCALE_FLOOR)
        self._cache.clear()
        p0 = np.asarray(p0, dtype=float)
        scale = self.curvature_scaling(p0) if self.scaled else np.ones(self.n)
        self.parameter_scale = scale
        lo, hi = np.array(self.bounds(), dtype=float).T
        stall_rtol = _STALL_RTOL if stall_rtol is None else stall_rtol
        monitor = _Stagnation(self, scale, stall_rtol)
        constraints = [{"type": "ineq", "fun": lambda u: self.ineq(u * scale),
                        "jac": lambda u: self.ineq_jac(u * scale) * scale}]
        if not self.free_end:  # exact terminal conditions: v(Xf) = vf
            constraints.insert(0, {"type": "eq", "fun": lambda u: self.eq(u * scale),
                                   "jac": lambda u: self.eq_jac(u * scale) * scale})
        res = minimize(
            lambda u: self.objective(u * scale), p0 / scale,
            jac=lambda u: self.objective_grad(u * scale) * scale, method="SLSQP",
            bounds=list(zip(lo / scale, hi / scale)), constraints=constraints,
            options={"maxiter": maxiter, "ftol": ftol}, callback=monitor,
        )
        res.x = np.asarray(res.x, dtype=float) * scale
        res.stalled = monitor.stalled
        if monitor.stalled:
            res.x = monitor.best_p
            res.success = True
            res.status = 0
            res.message = (f"converged: the objective of the feasible iterates changed by less "
                           f"than {stall_rtol:g} (relative) over {_STALL_WINDOW} iterations")
        return res


class _Stagnation:
    """SLSQP callback: stop when the feasible iterates' objective no longer improves.

    SLSQP's own test needs |f - f_prev| < ftol *and* the constraint violation < ftol at one
    iterate. On min-time the iterates creep along a flat valley of the y >= F constraints with
    line-search steps that now and then leave the equality by 1e-3..1e-2 (paper-3 at M 1.45:
    t_f settled to 1e-6 s by iteration ~60, but no iterate met both tests within 200; paper-1
    needed ~130). An iterate is feasible when every constraint row holds within
    ``_STALL_FEASIBILITY`` (scaled rows: 1e-3 ft/s of v(Xf), 1e-5 rad of alpha, 1e-3 ft of
    y - F, far inside :class:`Tolerances`); the run stops when the best feasible objective has
    improved by less than ``_STALL_RTOL`` of itself over the last ``_STALL_WINDOW`` iterations.
    """

    def __init__(self, problem, scale, rtol):
        self.problem = problem
        self.rtol = rtol
        self.scale = scale
        self.best_f = math.inf
        self.best_p = None
        self.history = []
        self.iterates = []
        self.stalled = False

    def __call__(self, intermediate_result):
        p = np.asarray(intermediate_result.x, dtype=float) * self.scale
        out = self.problem.evaluate(p, False)[0]
        equality = 0.0 if self.problem.free_end else abs(out[1])
        violation = max(equality, -min(out[2:].min(), 0.0))
        if violation <= _STALL_FEASIBILITY and out[0] < self.best_f:
            self.best_f = float(out[0])
            self.best_p = p.copy()
        self.history.append(self.best_f)
        self.iterates.append(float(out[0]))
        # infeasible iterates far below the best feasible one: SLSQP is still descending along
        # the constraints (paper-2 with terminal="env": ten slightly infeasible iterates in a row
        # while J fell by a quarter), not stalled
        recent = min(self.iterates[-_STALL_WINDOW:])
        descending = recent < self.best_f - _STALL_WINDOW * self.rtol * abs(self.best_f)
        if (len(self.history) > _STALL_WINDOW and math.isfinite(self.history[-1 - _STALL_WINDOW])
                and not descending):
            if self.history[-1 - _STALL_WINDOW] - self.best_f <= self.rtol * abs(self.best_f):
                self.stalled = True
                raise StopIteration


# ---------------------------------------------------------------------- helpers
_DEPARTURE_MIN_FT = 1.0  # |y0 - F(0)| (or its slope equivalent) below which there is no zone
_DEPARTURE_ZONE_FACTOR = 2.0  # zone length / the fastest rest-to-rest altitude change
_DEPARTURE_STEP_PER_NODE = 4  # integration steps per dense node interval in the zone
_DEPARTURE_MIN_LOAD_G = 0.1  # the push and pull estimates use at least this load change [g]
_DEPARTURE_MAX_SHARE = 0.5  # the zone covers at most this share of Xf
# output (and re-simulation) points per dense node interval: alpha swings between its bounds
# within a few hundred feet there, and the re-simulation's alpha(t) spline through the output
# points must resolve that (paper-2, 183 ft node spacing: 25 ft output step, altitude gap
# 3.9 ft at Xf from the dive's alpha error; 10 ft: 0.70 ft; 5 ft: 0.19 ft)
_DEPARTURE_OUTPUT_PER_NODE = 32
# the judge's checks on the fine grid
_INTERIOR_MARGIN_DEG = 0.05  # alpha counts as interior (or a g-limit as active) beyond this [deg]
_LIMIT_MATCH_DEG = 1e-9  # an admissible alpha this close to a bound is that bound [deg]


def departure_zone_ft(scenario: Scenario) -> float:
    """Length [ft] of the departure zone: where the optimum may leave F fast (0 if none).

    A start off F (|y0 - F(0)| or the flight-path mismatch) makes the TF optimum close the gap
    as fast as the aircraft can: alpha at its (g-limited) lower bound, then at its upper bound
    (paper-2: 300 ft above F in ~1,800 ft). The spline's subdivision nodes are far too sparse
    for that (paper-2: 1,663 ft apart; J 108.0 s against 96.2 s converged). The estimate: the
    fastest rest-to-rest change h of the deviation with vertical accelerations a_push =
    g (1 - n_lo), a_pull = g (n_hi - 1) (n_lo, n_hi the load factors at the admissible alpha
    bounds at the start) takes t = sqrt(2 h (1/a_push + 1/a_pull)); the zone is
    ``_DEPARTURE_ZONE_FACTOR`` times the distance v0 t flown meanwhile (room for the overshoot).
    """
    from tfenv.aircraft import alpha_limits

    terrain = scenario.terrain
    ac = scenario.aircraft.arrays()
    y0, v0 = scenario.initial_altitude_ft, scenario.initial_speed_fps
    g = scenario.aircraft.gravity_fps2
    w = scenario.aircraft.weight_lb
    lo, hi = alpha_limits(ac, y0, v0)
    n_lo = aero_forces(ac, y0, v0, lo)[0] / w
    n_hi = aero_forces(ac, y0, v0, hi)[0] / w
    a_push = g * max(1.0 - n_lo, _DEPARTURE_MIN_LOAD_G)
    a_pull = g * max(n_hi - 1.0, _DEPARTURE_MIN_LOAD_G)
    height = abs(y0 - float(terrain.reference(0.0)))
    slope = math.tan(math.radians(scenario.initial_flight_path_deg)) - float(terrain.reference(0.0, 1))
    # a vertical-speed mismatch v0 * slope costs the altitude it takes to stop it
    height += (v0 * slope) ** 2 / (2.0 * min(a_push, a_pull))
    if height < _DEPARTURE_MIN_FT:
        return 0.0
    t = math.sqrt(2.0 * height * (1.0 / a_push + 1.0 / a_pull))
    return min(_DEPARTURE_ZONE_FACTOR * v0 * t, _DEPARTURE_MAX_SHARE * scenario.final_downrange_ft)


def _initial_deviation(spline: DeviationSpline, taper_ft: float) -> np.ndarray:
    """Start the path at y0 and join F smoothly (a cosine taper over ``taper_ft``).

    A free end (``terminal="env"``) starts at the exact terminal conditions (zero offsets).
    """
    x = spline.nodes_ft
    d0 = spline.start_value_ft
    w = np.where(x < taper_ft, 0.5 * (1.0 + np.cos(np.pi * np.minimum(x / taper_ft, 1.0))), 0.0)
    d = d0 * w
    return np.concatenate([d[1:-1], np.zeros(spline.n_free - spline.n_interior)])


def _switch_for_final_speed(problem: _Problem, free_dev) -> float:
    """Full-to-zero switch point [ft] that meets v(Xf) = vf on a given path (bisection)."""
    def final_speed(s):
        p = problem.pack(free_dev, [s])
        return problem.fly(p)[2] - problem.vf

    lo, hi = 0.0, problem.xf
    f_lo, f_hi = final_speed(lo), final_speed(hi)
    if f_lo >= 0.0:
        return lo
    if f_hi <= 0.0:
        return hi
    for _ in range(_SWITCH_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if final_speed(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def detect_switching(x_ft, throttle, threshold: float = 0.5, min_length_ft: float = 0.0):
    """Switching structure of a throttle history: (switch points [ft], levels).

    Levels are 1 where eta > threshold and 0 elsewhere; switch points are the crossings of the
    threshold (linear interpolation). Runs shorter than ``min_length_ft`` are merged away.
    """
    x = np.asarray(x_ft, dtype=float)
    eta = np.asarray(throttle, dtype=float)
    on = eta > threshold
    levels = [float(on[0])]
    points = []
    for i in range(1, x.size):
        if on[i] != on[i - 1]:
            e0, e1 = eta[i - 1] - threshold, eta[i] - threshold
            w = e0 / (e0 - e1) if e0 != e1 else 0.5
            points.append(float(x[i - 1] + w * (x[i] - x[i - 1])))
            levels.append(float(on[i]))
    # merge runs that are too short
    changed = True
    while changed and points:
        changed = False
        edges = [x[0]] + points + [x[-1]]
        for k in range(len(levels)):
            if edges[k + 1] - edges[k] < min_length_ft and len(levels) > 1:
                if k == 0:
                    del points[0]
                    del levels[0]
                elif k == len(levels) - 1:
                    del points[-1]
                    del levels[-1]
                else:
                    del points[k - 1: k + 1]
                    del levels[k: k + 2]
                changed = True
                break
    return points, levels


def _interior_intervals(x, eta, low=0.02, high=0.98):
    """Intervals [ft] of x where low < eta < high."""
    inside = (eta > low) & (eta < high)
    intervals = []
    start = None
    for i in range(x.size):
        if inside[i] and start is None:
            start = x[max(i - 1, 0)]
        if not inside[i] and start is not None:
            intervals.append([float(start), float(x[i])])
            start = None
    if start is not None:
        intervals.append([float(start), float(x[-1])])
    return intervals


def _resolve_scenario(scenario) -> Scenario:
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario or a scenario name, got {type(scenario).__name__}")
    _check_start(scenario)
    return scenario


def _check_start(scenario: Scenario) -> None:
    """Reject a start below the ground, as the environment's reset does (issue 12 item 7)."""
    y0 = scenario.initial_altitude_ft
    ground0 = float(scenario.terrain.ground(0.0))
    if not (math.isfinite(y0) and y0 >= ground0):
        raise ValueError(f"the start of scenario {scenario.name!r} is below the ground: "
                         f"initial_altitude_ft must be >= the ground at x = 0 ({ground0:g} ft), "
                         f"got {y0!r}")


def _objective_weights(objective, phi, length_scale_ft):
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {', '.join(OBJECTIVES)}")
    ell = validate_length_scale(length_scale_ft)
    if objective == "min-time":
        return 1.0, ell
    if objective == "ptf":
        return 0.0, ell
    phi = validate_phi(phi)
    if not 0.0 < phi < 1.0:
        raise ValueError(f"objective 'tf' needs 0 < phi < 1, got {phi}; use 'min-time' or 'ptf'")
    return phi, ell


# ---------------------------------------------------------------------- the solver
def solve(scenario: Scenario | str, objective: str = "tf", phi: float = 0.5,
          length_scale_ft: float = 30.0, throttle: str = "auto", node_subdivisions: int = 2,
          departure_nodes: int = 20, throttle_nodes: int = 16, switch_levels=None,
          step_ft: float = 200.0, output_step_ft: float = 25.0, maxiter: int = 200,
          ftol: float = 1e-10, verify: bool = True, chattering: bool | None = None,
          terminal: str = "env", cost_model: CostModel | None = None,
          shape_tolerance_ft: float = SHAPE_TOLERANCE_FT, tolerances: Tolerances | None = None,
          initial=None) -> OptimalResult:
    """The optimal trajectory of a scenario by inverse dynamics and SQP (SPEC section 7).

    Parameters
    ----------
    scenario : Scenario or str
        A :class:`tfenv.scenarios.Scenario` or a paper case name (``"paper-1"`` ...).
    objective : {"tf", "min-time", "ptf"}
        ``tf``: J of Eq. (16) with 0 < phi < 1; ``min-time``: phi = 1 with y >= F (17);
        ``ptf``: phi = 0.
    phi, length_scale_ft : float
        Time weight (``tf`` only; default 0.5, the paper's and the environment's) and deviation
        length scale ell [ft] of Eq. (16) (default 30 ft, the environment's; 1 ft reproduces the
        paper, SPEC section 5). Compare a policy only with a solution of its own phi and ell.
    throttle : {"auto", "piecewise-linear", "bang-bang"}
        Throttle parametrization (module docstring); ``switch_levels`` (0/1 values, default
        ``[1, 0]``) the bang-bang structure, ``throttle_nodes`` the piecewise-linear nodes.
    node_subdivisions, shape_tolerance_ft, departure_nodes, step_ft, output_step_ft
        The discretization (module docstring, *Discretization*).
    maxiter, ftol : SLSQP options.
    verify : bool
        Re-simulate through tfenv's integrator (recommended; ``success`` requires it).
    chattering : bool, optional
        Allow the load-factor chattering brake on coasting arcs (the relaxed control: the
        environment lets alpha switch between its g-limited bounds every step, so a smooth-alpha
        optimum is no lower bound). Default: on for min-time and for ``terminal="env"`` (the
        yardstick J*), off for ``terminal="exact"`` (the paper's table).
    terminal : {"env", "exact"}
        ``env`` (default): min J + P_f over the environment's terminal set (P_f of
        :func:`tfenv.cost.terminal_penalty`, zero inside the tolerance box, C1 outside; the
        terminal speed, flight-path angle and altitude free): its ``priced_cost`` is the
        yardstick J* of every policy's J + P_f. ``exact``: the paper's terminal conditions (14),
        (45) as equalities (``tfbench paper``).
    cost_model : tfenv.cost.CostModel, optional
        The cost model whose terminal tolerances and weight price the arrival (``env``);
        default ``CostModel()`` (TerrainFollow-v0's); its phi and ell become the objective's.
    tolerances : Tolerances, optional
        The judge's acceptance tolerances of ``success``; default ``Tolerances()``.
    initial : OptimalResult or dict, optional
        An initial guess with ``x_ft``, ``altitude_ft`` and ``throttle`` arrays (an
        ``OptimalResult``, a collocation's dict) in place of the default (z = F joined from y0
        by a taper, one full-to-zero switch that meets vf): the spline starts at the
        least-squares fit of its deviation from F, the throttle at its values or its switching
        structure. Used by the multi-start (:func:`optimal.optima.solve_optimum`) and
        ``benchmarks/crosscheck.py``.

    Returns
    -------
    OptimalResult
        Judged: ``status`` and ``stop_reason`` say how it ended, ``message`` says it in words.

    Raises
    ------
    ValueError
        Bad arguments (unknown objective or throttle mode, phi out of range, bad node counts).
        An infeasible scenario does not raise: it returns ``success=False`` with the cause.
    """
    from optimal.blas import single_blas_thread

    with single_blas_thread():
        return _solve(scenario, objective, phi, length_scale_ft, throttle, node_subdivisions,
                      departure_nodes, throttle_nodes, switch_levels, step_ft, output_step_ft,
                      maxiter, ftol, verify, chattering, terminal, cost_model, shape_tolerance_ft,
                      tolerances, initial)


def _initial_arrays(initial) -> dict:
    """The x_ft, altitude_ft and throttle arrays of an initial guess (see :func:`solve`)."""
    arrays = getattr(initial, "arrays", initial)
    try:
        out = {k: np.asarray(arrays[k], dtype=float) for k in ("x_ft", "altitude_ft", "throttle")}
    except (KeyError, TypeError, IndexError) as exc:
        raise ValueError("initial must be an OptimalResult or a mapping with x_ft, altitude_ft "
                         f"and throttle arrays ({exc})") from None
    n = out["x_ft"].size
    if n < 2 or any(v.shape != (n,) for v in out.values()) or not np.all(np.diff(out["x_ft"]) > 0):
        raise ValueError("initial: x_ft must be increasing and altitude_ft, throttle of its length")
    return out


def _fit_deviation(problem: _Problem, guess: dict) -> np.ndarray:
    """Free spline parameters [ft] whose path fits an initial guess's altitude (least squares)."""
    x = np.linspace(0.0, problem.xf, 8 * problem.spline.nodes_ft.size)
    dev = (np.interp(x, guess["x_ft"], guess["altitude_ft"])
           - problem.scenario.terrain.reference(x))
    a, b = problem.spline.values_matrix(x)
    free = np.linalg.lstsq(a, dev - b, rcond=None)[0]
    lo, hi = np.array(problem.bounds(), dtype=float)[: problem.n_dev].T * problem.dev_scale
    return np.clip(free, lo, hi)


def _check_options(throttle, departure_nodes, throttle_nodes, step_ft, output_step_ft, terminal,
                   cost_model, tolerances) -> None:
    """Reject bad discretization, terminal, cost-model and tolerance arguments of :func:`solve`."""
    if throttle not in THROTTLE_MODES:
        raise ValueError(f"unknown throttle mode {throttle!r}; choose one of {', '.join(THROTTLE_MODES)}")
    if int(departure_nodes) != departure_nodes or departure_nodes < 0:
        raise ValueError(f"departure_nodes must be an integer >= 0, got {departure_nodes!r}")
    if int(throttle_nodes) != throttle_nodes or throttle_nodes < 2:
        raise ValueError(f"throttle_nodes must be an integer >= 2, got {throttle_nodes!r}")
    if not (step_ft > 0 and output_step_ft > 0):
        raise ValueError("step_ft and output_step_ft must be > 0")
    if terminal not in TERMINAL_MODES:
        raise ValueError(f"unknown terminal mode {terminal!r}; choose one of {', '.join(TERMINAL_MODES)}")
    if cost_model is not None and not isinstance(cost_model, CostModel):
        raise ValueError(f"cost_model must be a tfenv.cost.CostModel, got {type(cost_model).__name__}")
    if tolerances is not None and not isinstance(tolerances, Tolerances):
        raise ValueError(f"tolerances must be an optimal.Tolerances, got {type(tolerances).__name__}")


class _Statement(NamedTuple):
    """The problem :func:`solve` was asked, validated: the problem first, then the result."""

    scenario: Scenario
    common: dict  # the _Problem arguments that every stage shares
    settings: dict  # the arguments of _run: SLSQP's options and the judge's
    guess: dict | None  # the initial guess's arrays (``initial``), or None


def _state_problem(scenario, objective, phi, length_scale_ft, throttle, node_subdivisions,
                   departure_nodes, throttle_nodes, step_ft, output_step_ft, maxiter, ftol,
                   verify, chattering, terminal, cost_model, shape_tolerance_ft, tolerances,
                   initial) -> _Statement:
    """Check :func:`solve`'s arguments and state the NLP: nodes, grids, scales, pricing."""
    sc = _resolve_scenario(scenario)
    phi_eff, ell = _objective_weights(objective, phi, length_scale_ft)
    guess = None if initial is None else _initial_arrays(initial)
    _check_options(throttle, departure_nodes, throttle_nodes, step_ft, output_step_ft, terminal,
                   cost_model, tolerances)
    pricing = dataclasses.replace(cost_model or CostModel(), phi=phi_eff, length_scale_ft=ell)
    zone = departure_zone_ft(sc) if departure_nodes else 0.0
    knots = shape_knots(sc.terrain, shape_tolerance_ft)
    nodes = node_grid(knots, node_subdivisions, zone, int(departure_nodes))
    fine_step = zone / max(int(departure_nodes), 1) / _DEPARTURE_STEP_PER_NODE if zone else None
    min_time = objective == "min-time"
    dev_scale = _DEVIATION_UNIT_FT if min_time else min(ell, _DEVIATION_UNIT_FT)
    if chattering is None:
        chattering = min_time or terminal == "env"
    common = dict(scenario=sc, phi=phi_eff, ell=ell, min_time=min_time, nodes=nodes,
                  step_ft=float(step_ft), dev_scale_ft=dev_scale, chatter=bool(chattering),
                  scaled=min_time or zone > 0.0, fine_until_ft=zone, fine_step_ft=fine_step,
                  terminal_cost=pricing.arrays() if terminal == "env" else None)
    settings = dict(objective=objective, output_step_ft=float(output_step_ft), maxiter=maxiter,
                    ftol=ftol, verify=verify, pricing=pricing, tol=tolerances or Tolerances())
    return _Statement(sc, common, settings, guess)


def _initial_path(probe: _Problem, statement: _Statement, terminal: str):
    """The initial path's free deviation [ft] and the full-to-zero switch [ft] that meets vf on
    it. Shortens SQP's budget in ``statement.settings`` when vf looks out of reach."""
    guess = statement.guess
    taper = min(_TAPER_MAX_FT, _TAPER_SHARE * probe.xf)
    if terminal == "env" and probe.fine_until_ft > 0.0:
        taper = probe.fine_until_ft  # join F within the departure zone, as the optimum does
    dev0 = _initial_deviation(probe.spline, taper) if guess is None else _fit_deviation(probe, guess)
    s0 = _switch_for_final_speed(probe, dev0)
    full = probe.fly(probe.pack(dev0, [probe.xf]))[2]
    if full < probe.vf - _UNREACHABLE_SHARE * probe.vf:
        # even full throttle all the way falls well short of vf on the initial path: give SQP a
        # short budget to find a path that does, then let the checks report the cause
        statement.settings["maxiter"] = min(statement.settings["maxiter"], _UNREACHABLE_MAXITER)
    return dev0, s0


def _piecewise_linear_stage(statement: _Statement, probe: _Problem, dev0, s0, throttle,
                            throttle_nodes, started):
    """The piecewise-linear throttle stage: (its result, its free deviation [ft], the switch
    points [ft] and levels read off it for the bang-bang stage of ``auto``)."""
    ftol = statement.settings["ftol"]
    tnodes = np.linspace(0.0, probe.xf, int(throttle_nodes))
    pl = _Problem(mode="piecewise-linear", throttle_nodes_ft=tnodes, **statement.common)
    spacing = tnodes[1] - tnodes[0]
    eta0 = np.clip((s0 - tnodes) / spacing + 0.5, 0.0, 1.0)
    if statement.guess is not None:
        eta0 = np.clip(np.interp(tnodes, statement.guess["x_ft"], statement.guess["throttle"]),
                       0.0, 1.0)
    pl_settings = dict(statement.settings)
    if throttle == "auto":
        pl_settings["ftol"] = max(ftol, _STRUCTURE_FTOL)
        pl_settings["stall_rtol"] = _STRUCTURE_STALL_RTOL
    pl_result, pl_p = _run(pl, pl.pack(dev0, eta0), started, **pl_settings)
    pl_result.nfev += probe.n_kernel
    points, levels = detect_switching(pl_result.x_ft, pl_result.throttle,
                                      min_length_ft=_MIN_PIECE_SHARE * probe.xf)
    if len(levels) == 1:  # no switch at all: keep one, at the end, so the NLP has a parameter
        levels = levels + [1.0 - levels[0]]
        points = [probe.xf]
    return pl_result, pl.free_dev(pl_p), points, levels


def _bang_bang_start(statement: _Statement, probe: _Problem, s0, switch_levels):
    """The switch points [ft] and levels of a bang-bang-only solve: ``switch_levels`` (default
    one full-to-zero switch, at s0) or the initial guess's structure."""
    guess = statement.guess
    levels = [1.0, 0.0] if switch_levels is None else [float(v) for v in switch_levels]
    if any(v not in (0.0, 1.0) for v in levels) or len(levels) < 2:
        raise ValueError(f"switch_levels must be two or more 0/1 values, got {switch_levels!r}")
    guessed = None
    if guess is not None and switch_levels is None:
        guessed = detect_switching(guess["x_ft"], guess["throttle"],
                                   min_length_ft=_MIN_PIECE_SHARE * probe.xf)
        if len(guessed[1]) < 2:
            guessed = None
    if guessed is not None:
        return guessed
    if levels == [1.0, 0.0]:
        return [s0], levels
    return list(np.linspace(0.0, probe.xf, len(levels) + 1)[1:-1]), levels


def _solve(scenario, objective, phi, length_scale_ft, throttle, node_subdivisions,
           departure_nodes, throttle_nodes, switch_levels, step_ft, output_step_ft, maxiter, ftol,
           verify, chattering, terminal, cost_model, shape_tolerance_ft, tolerances, initial):
    """:func:`solve` in the caller's BLAS threads: the statement, the stages, the result."""
    started = time.perf_counter()
    statement = _state_problem(scenario, objective, phi, length_scale_ft, throttle,
                               node_subdivisions, departure_nodes, throttle_nodes, step_ft,
                               output_step_ft, maxiter, ftol, verify, chattering, terminal,
                               cost_model, shape_tolerance_ft, tolerances, initial)
    # the initial path and a full-to-zero throttle that meets vf on it
    probe = _Problem(mode="bang-bang", levels=[1.0, 0.0], **statement.common)
    dev0, s0 = _initial_path(probe, statement, terminal)
    pl_result = None
    if throttle in ("auto", "piecewise-linear"):
        pl_result, dev_start, points, levels = _piecewise_linear_stage(
            statement, probe, dev0, s0, throttle, throttle_nodes, started)
        if throttle == "piecewise-linear":
            return pl_result
    else:
        dev_start = dev0
        points, levels = _bang_bang_start(statement, probe, s0, switch_levels)
    bb = _Problem(mode="bang-bang", levels=levels, **statement.common)
    bb_result, _ = _run(bb, bb.pack(dev_start, points), started, **statement.settings)
    if pl_result is not None:
        bb_result.piecewise_linear = pl_result
        bb_result.nit += pl_result.nit
        bb_result.nfev += pl_result.nfev
        bb_result.njev += pl_result.njev
    else:
        bb_result.nfev += probe.n_kernel
    bb_result.solve_time_s = time.perf_counter() - started
    return bb_result


def _run(problem: _Problem, p0, started, objective, output_step_ft, maxiter, ftol, verify,
         pricing, tol, stall_rtol=None):
    res = problem.run_slsqp(p0, maxiter, ftol, stall_rtol)
    p = np.asarray(res.x, dtype=float)
    result = _build_result(problem, p, res, objective, output_step_ft, started, verify, pricing,
                           tol)
    return result, p


# ---------------------------------------------------------------------- the result
def _trajectory(problem: _Problem, p, output_step_ft):
    """The path of parameters p flown on the fine output grid: (J, t_f, v(Xf), the record,
    the public arrays of :data:`optimal.result.ARRAY_FIELDS`)."""
    sc = problem.scenario
    terrain = sc.terrain
    fine_out = None
    if problem.fine_step_ft is not None:
        fine_out = (problem.fine_step_ft * _DEPARTURE_STEP_PER_NODE / _DEPARTURE_OUTPUT_PER_NODE)
    xg = integration_grid(problem.spline.nodes_ft, output_step_ft, problem.fine_until_ft, fine_out)
    cost, tf, vf, rec = problem.fly(p, xg)
    alpha = rec[:, R_ALPHA]
    v = rec[:, R_V]
    z = rec[:, R_Z]
    lift = np.array([aero_forces(problem.ac, z[i], v[i], alpha[i])[0] for i in range(xg.size)])
    arrays = {
        "x_ft": xg,
        "t_s": rec[:, R_T].copy(),
        "altitude_ft": z.copy(),
        "speed_fps": v.copy(),
        "mach": v / sc.aircraft.speed_of_sound_fps,
        "flight_path_deg": rec[:, R_GAMMA] * _DEG,
        "alpha_deg": alpha * _DEG,
        "throttle": rec[:, R_ETA].copy(),
        "reference_altitude_ft": terrain.reference(xg),
        "ground_ft": terrain.ground(xg),
        "deviation_ft": rec[:, R_D].copy(),
        "load_factor_g": lift / sc.aircraft.weight_lb,
        "alpha_min_deg": rec[:, R_ALPHA_LO] * _DEG,
        "alpha_max_deg": rec[:, R_ALPHA_HI] * _DEG,
        "cost_so_far": rec[:, R_J].copy(),
        "brake": rec[:, R_BRAKE].copy(),
        "chatter_high_fraction": rec[:, R_CHATTER_HIGH].copy(),
    }
    return cost, tf, vf, rec, arrays


def _parameters(problem: _Problem, p, arrays):
    """(the exact parameters of :data:`optimal.result.PARAMETER_FIELDS`, switch points [ft],
    levels): the bang-bang schedule's own, or where a piecewise-linear eta crosses 1/2."""
    tx, tv = problem.schedule(p)
    node_dev = problem.spline.node_values(problem.free_dev(p))
    end_slope = problem.spline.end_data(problem.free_dev(p))[1]
    parameters = {"node_x_ft": problem.spline.nodes_ft.copy(), "node_deviation_ft": node_dev,
                  "node_end_slopes": np.array([problem.spline.start_slope, end_slope]),
                  "throttle_x_ft": tx, "throttle_values": tv}
    if problem.mode == "bang-bang":
        switches = [float(s) for s in tx[1:-1:2]]
        levels = [float(level) for level in problem.levels]
    else:
        switches, levels = detect_switching(arrays["x_ft"], arrays["throttle"])
    return parameters, switches, levels


def _theorem_checks(problem: _Problem, arrays, rec, switches, levels) -> dict:
    """SPEC section 5's statements about the optimum, checked on the fine grid."""
    aircraft = problem.scenario.aircraft
    xg = arrays["x_ft"]
    alpha = rec[:, R_ALPHA]
    margin = np.minimum(alpha - rec[:, R_ALPHA_LO], rec[:, R_ALPHA_HI] - alpha) * _DEG
    interior = [] if problem.mode == "bang-bang" else _interior_intervals(xg, arrays["throttle"])
    bounds_margin = np.minimum(alpha * _DEG - aircraft.alpha_min_deg,
                               aircraft.alpha_max_deg - alpha * _DEG)
    g_limited = margin < bounds_margin - _LIMIT_MATCH_DEG
    return {
        # SPEC section 5: alpha strictly inside its bounds (Eq. (44)) everywhere
        "alpha_interior": bool(np.all(bounds_margin > _INTERIOR_MARGIN_DEG)),
        "alpha_bounds_margin_deg": float(bounds_margin.min()),
        # the g-limit narrows the admissible alpha (ours, SPEC section 2); active where margin ~ 0
        "load_factor_limit_active": bool(np.any(g_limited & (margin < _INTERIOR_MARGIN_DEG))),
        "alpha_margin_deg": float(margin.min()),
        "alpha_margin_at_ft": float(xg[int(np.argmin(margin))]),
        "alpha_range_deg": [float(arrays["alpha_deg"].min()), float(arrays["alpha_deg"].max())],
        "load_factor_range_g": [float(arrays["load_factor_g"].min()),
                                float(arrays["load_factor_g"].max())],
        "n_switches": len(switches),
        "switch_sequence": levels,
        "interior_throttle_intervals_ft": interior,
    }


def _terminal_errors(problem: _Problem, arrays, vf) -> dict:
    """The arrival's misses of the terminal conditions (14), (45) [-, deg, ft]."""
    sc = problem.scenario
    return {
        "terminal_mach_error": float((vf - problem.vf) / sc.aircraft.speed_of_sound_fps),
        "terminal_flight_path_error_deg": float(arrays["flight_path_deg"][-1]
                                                - sc.final_flight_path_deg),
        "terminal_altitude_error_ft": float(arrays["altitude_ft"][-1] - sc.final_altitude_ft),
    }


def _alpha_excess_problem(problem: _Problem, arrays, excess) -> str:
    """Where and why the path needs an alpha beyond the admissible interval (the worst point)."""
    aircraft = problem.scenario.aircraft
    worst = int(np.argmax(excess))
    a_bad = arrays["alpha_deg"][worst]
    if a_bad > arrays["alpha_max_deg"][worst]:
        limit = arrays["alpha_max_deg"][worst]
        which = ("alpha bound" if abs(limit - aircraft.alpha_max_deg) < _LIMIT_MATCH_DEG
                 else "load-factor limit n_max")
    else:
        limit = arrays["alpha_min_deg"][worst]
        which = ("alpha bound" if abs(limit - aircraft.alpha_min_deg) < _LIMIT_MATCH_DEG
                 else "load-factor limit n_min")
    return (f"the path cannot be flown at x = {arrays['x_ft'][worst]:,.0f} ft: it needs alpha = "
            f"{a_bad:.1f} deg beyond the admissible {limit:.1f} deg ({which}); the terrain is too "
            "steep or too sharply curved for the aircraft's alpha bounds and load-factor limits")


def _feasibility_problems(problem: _Problem, arrays, excess, vf, terminal_errors, pricing,
                          tol: Tolerances) -> list:
    """The constraints the final path violates beyond ``tol``, each said with its place."""
    xg = arrays["x_ft"]
    a0 = problem.a0
    problems = []
    if excess.max() > tol.alpha_deg:
        problems.append(_alpha_excess_problem(problem, arrays, excess))
    slow = np.nonzero(arrays["speed_fps"] < problem.vmin)[0]
    if slow.size:
        problems.append(f"the speed falls below Mach {_STALL_MACH} at x = {xg[slow[0]]:,.0f} ft")
    deviation = arrays["deviation_ft"]
    if problem.min_time and deviation.min() < -tol.min_deviation_ft:
        i = int(np.argmin(deviation))
        problems.append(f"min-time path is {-deviation[i]:.1f} ft below F at x = {xg[i]:,.0f} ft")
    if problem.free_end:
        problems += _terminal_set_problems(problem, pricing, terminal_errors, vf,
                                           tol.terminal_box_factor)
    elif abs(vf - problem.vf) > tol.final_speed_fps:
        problems.append(
            f"terminal speed vf = {problem.vf:.1f} ft/s (Mach {problem.vf / a0:.3f}) unreachable: "
            f"the best trajectory found arrives at x = {problem.xf:,.0f} ft with "
            f"v = {vf:.1f} ft/s (Mach {vf / a0:.3f})")
    return problems


def _stop_reason(res) -> str:
    """Why SLSQP stopped (:data:`optimal.result.STOP_REASONS`)."""
    if getattr(res, "stalled", False):
        return STOP_STALLED
    return STOP_CONVERGED if res.success else STOP_NOT_CONVERGED


def _verdict(stop_reason: str, slsqp_message: str, problems: list, verification: dict):
    """The judge: (status, message) from the stop, the violated constraints and the
    re-simulation (:data:`optimal.result.STATUS_OPTIMAL` ...)."""
    if problems:
        return STATUS_INFEASIBLE, "infeasible: " + "; ".join(problems)
    if stop_reason == STOP_NOT_CONVERGED:
        return STATUS_NOT_CONVERGED, f"SLSQP did not converge: {slsqp_message}"
    if verification and not verification["agrees"]:
        return STATUS_DISAGREES, ("re-simulation disagrees with the path: "
                                  + verification["disagreement"])
    if stop_reason == STOP_STALLED:
        return STATUS_OPTIMAL, ("optimal: SLSQP stopped on stagnation (objective settled), "
                                "constraints hold")
    return STATUS_OPTIMAL, "optimal: SLSQP converged, constraints hold"


def _build_result(problem: _Problem, p, res, objective, output_step_ft, started, verify, pricing,
                  tol):
    """The judged result of SLSQP's answer p: arrays, theorem checks, feasibility, verdict."""
    cost, tf, vf, rec, arrays = _trajectory(problem, p, output_step_ft)
    parameters, switches, levels = _parameters(problem, p, arrays)
    theorem = _theorem_checks(problem, arrays, rec, switches, levels)
    alpha = rec[:, R_ALPHA]
    excess = np.maximum(rec[:, R_ALPHA_LO] - alpha, alpha - rec[:, R_ALPHA_HI]) * _DEG
    terminal_errors = _terminal_errors(problem, arrays, vf)
    penalty = float(terminal_penalty(pricing.arrays(), terminal_errors["terminal_mach_error"],
                                     math.radians(terminal_errors["terminal_flight_path_error_deg"]),
                                     terminal_errors["terminal_altitude_error_ft"]))
    problems = _feasibility_problems(problem, arrays, excess, vf, terminal_errors, pricing, tol)
    verification = {}
    if verify:
        measured = resimulate(problem.scenario, problem.phi, problem.ell, arrays, switches, levels,
                              problem.mode, cost,
                              terminal_state=_path_end(arrays) if problem.free_end else None)
        verification = judge_resimulation(measured, tol)
    stop_reason = _stop_reason(res)
    status, message = _verdict(stop_reason, res.message, problems, verification)
    deviation = arrays["deviation_ft"]
    return OptimalResult(
        success=status == STATUS_OPTIMAL, status=status, message=message, stop_reason=stop_reason,
        nit=int(res.nit), nfev=int(problem.n_kernel), njev=int(getattr(res, "njev", 0) or 0),
        scenario=problem.scenario.name, objective=objective, throttle_mode=problem.mode,
        phi=problem.phi, length_scale_ft=problem.ell, cost=float(cost),
        terminal="env" if problem.free_end else "exact", terminal_penalty=penalty,
        priced_cost=float(cost + penalty), **terminal_errors, time_of_flight_s=float(tf),
        deviation_cost=float(cost - problem.phi * tf), switch_points_ft=switches,
        switch_levels=levels, solve_time_s=time.perf_counter() - started,
        final_speed_fps=float(vf), final_speed_error_fps=float(vf - problem.vf),
        max_alpha_violation_deg=float(max(excess.max(), 0.0)),
        min_deviation_ft=float(deviation.min()),
        max_abs_deviation_ft=float(np.abs(deviation).max()),
        n_altitude_nodes=int(problem.spline.nodes_ft.size),
        n_throttle_parameters=int(problem.n_thr), n_parameters=int(problem.n),
        integration_step_ft=float(problem.step_ft), verification=verification, theorem=theorem,
        arrays=arrays, parameters=parameters,
    )


def _path_end(arrays) -> dict:
    """The path's own arrival state (speed [ft/s], flight-path angle [deg], altitude [ft])."""
    return {"speed_fps": float(arrays["speed_fps"][-1]),
            "flight_path_deg": float(arrays["flight_path_deg"][-1]),
            "altitude_ft": float(arrays["altitude_ft"][-1])}


def _terminal_set_problems(problem: _Problem, pricing: CostModel, errors: dict, vf: float,
                           factor: float) -> list:
    """terminal="env": the terminal conditions the arrival misses by more than ``factor``
    (:attr:`Tolerances.terminal_box_factor`) of the environment's tolerances (out of reach)."""
    a0 = problem.a0
    out = []
    if abs(errors["terminal_mach_error"]) > factor * pricing.terminal_tolerance_mach:
        out.append(
            f"terminal speed vf = {problem.vf:.1f} ft/s (Mach {problem.vf / a0:.3f}) unreachable "
            f"within {factor:g} x the environment's tolerance (Mach "
            f"{pricing.terminal_tolerance_mach:g}): the best trajectory found arrives at "
            f"x = {problem.xf:,.0f} ft with v = {vf:.1f} ft/s (Mach {vf / a0:.3f})")
    if abs(errors["terminal_flight_path_error_deg"]) > factor * pricing.terminal_tolerance_gamma_deg:
        out.append(f"terminal flight-path angle missed by "
                   f"{errors['terminal_flight_path_error_deg']:.2f} deg at x = {problem.xf:,.0f} ft")
    if abs(errors["terminal_altitude_error_ft"]) > factor * pricing.terminal_tolerance_altitude_ft:
        out.append(f"terminal altitude missed by {errors['terminal_altitude_error_ft']:.1f} ft "
                   f"at x = {problem.xf:,.0f} ft")
    return out
