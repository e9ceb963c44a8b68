"""Trapezoidal direct collocation of tfenv's model: the optimum's independent check, and a start.

Not used by :func:`optimal.solve` itself. On terrain beyond the flyability bounds the yardstick's
multi-start (:data:`optimal.multistart.COLLOCATION_START`) starts one SQP run from its solution
(``initial="reference"``, 60 intervals), so this module is part of the problem fingerprint
(:func:`optimal.cases.problem_fingerprint`); on the default tiers it stays an independent check.
Downrange x is the independent variable (Eqs. (33)-(35)); the
nodes carry the state (y, v, gamma) and the controls (alpha, eta); the defects are trapezoidal,
the rates come from :func:`tfenv.dynamics.derivatives` and the load factor from
:func:`tfenv.aircraft.aero_forces`, with alpha within (44) and n in [n_min, n_max] at every node.
Objectives: ``min-time`` (t_f, y >= F(x)) or ``tf`` (J of Eq. (16) with phi and ell, trapezoidal
in x, y >= G(x)). Terminal conditions: ``exact`` (y, v, gamma fixed at Xf) or ``env`` (free, the
arrival priced by :func:`tfenv.cost.terminal_penalty`, as ``optimal.solve(terminal="env")``).
SLSQP (dense), started from the TF optimum of :func:`optimal.solve` (``initial=None``) or, for an
independent start, from ``initial="reference"``: z = F, a linear speed ramp and full throttle
over the first 60 % of Xf.

Its solution after the throttle cut alternates alpha node to node between the two g-limits
(-3 / +9 g): the trapezoidal rule averages the lift of neighbouring nodes, so the path stays
smooth while the drag adds up -- the chattering speed brake that :func:`optimal.solve` models as
a relaxed control on coasting arcs (:func:`optimal.inverse_dynamics.chattering_mix`).

    python -m optimal.collocation --scenario paper-1 --intervals 100 --maxiter 300

(paper-1, 100 intervals, 300 iterations, ~12 min on 2 cores: t_f 61.08 s, one switch at 48.6 kft,
n alternating between -3 and +9 g after it.)

    python -m optimal.collocation --objective tf --terminal env --terrain 2 --intervals 60

(the environment's yardstick on test terrain 2, phi 0.5, ell 30 ft; prints J + P_f next to
``optimal.solve``'s ``priced_cost``.)
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from numba import njit
from scipy.optimize import minimize

from tfenv.aircraft import aero_forces
from tfenv.cost import CostModel, terminal_penalty
from tfenv.dynamics import derivatives
from tfenv.scenarios import PAPER_CASES, get_scenario

__all__ = ["solve_collocation"]

_VAR_SCALE = np.array([100.0, 1000.0, 0.1, 0.1, 1.0])  # y [ft], v [ft/s], gamma, alpha [rad], eta
_DEFECT_SCALE = np.array([100.0, 1000.0, 0.1])
_TIME_SCALE_S = 60.0
_LOAD_SCALE_G = 10.0


@njit(cache=True)
def _node_rates(ac, weight, z):
    """(dy/dx, dv/dx, dgamma/dx, dt/dx, n) at nodes z (n, 5) = (y, v, gamma, alpha, eta)."""
    out = np.empty((z.shape[0], 5))
    for i in range(z.shape[0]):
        d = derivatives(ac, z[i, 0], z[i, 1], z[i, 2], z[i, 3], z[i, 4])
        out[i, 0] = d[0] / d[1]  # Eq. (33), dh/dX = tan(gamma)
        out[i, 1] = d[2] / d[1]  # Eq. (34)
        out[i, 2] = d[3] / d[1]  # Eq. (35)
        out[i, 3] = 1.0 / d[1]
        out[i, 4] = aero_forces(ac, z[i, 0], z[i, 1], z[i, 3])[0] / weight
    return out


def _reference_start(sc, x):
    """An initial guess that does not come from optimal.solve: z = F, full throttle, then none."""
    a0 = sc.aircraft.speed_of_sound_fps
    v = np.interp(x, [0.0, x[-1]], [sc.initial_speed_fps, sc.final_speed_fps])
    return np.stack([sc.terrain.reference(x), np.maximum(v, 0.3 * a0),
                     np.arctan(sc.terrain.reference(x, 1)), np.full(x.size, 0.03),
                     (x < 0.6 * x[-1]).astype(float)], axis=1)


def _terminal(sc, terminal, cost_model, phi, ell):
    """The packed cost of the arrival's price (terminal="env"), None for "exact"."""
    if terminal not in ("env", "exact"):
        raise ValueError(f"terminal must be 'env' or 'exact', got {terminal!r}")
    if terminal == "exact":
        return None
    import dataclasses

    return dataclasses.replace(cost_model or CostModel(), phi=phi, length_scale_ft=ell).arrays()


def _terminal_price(cp, sc, z_end):
    """(P_f, dP_f/dz_end (5,)) of the last node (central differences of tfenv's penalty)."""
    a0 = sc.aircraft.speed_of_sound_fps
    gf, yf, vf = math.radians(sc.final_flight_path_deg), sc.final_altitude_ft, sc.final_speed_fps

    def price(z):
        return terminal_penalty(cp, (z[1] - vf) / a0, z[2] - gf, z[0] - yf)

    grad = np.zeros(5)
    for j, h in ((0, 1e-3), (1, 1e-3), (2, 1e-7)):
        zp, zm = z_end.copy(), z_end.copy()
        zp[j] += h
        zm[j] -= h
        grad[j] = (price(zp) - price(zm)) / (2 * h)
    return price(z_end), grad


class _Transcription:
    """The trapezoidal transcription: objective, defects and load-factor rows, with Jacobians."""

    def __init__(self, sc, intervals, phi, ell, cp):
        if sc.gust is not None:
            raise ValueError("scenario.gust must be None: the collocation cross-check flies "
                             "still air only (solve a gusty scenario with optimal.solve)")
        self.sc = sc
        self.intervals = intervals
        self.cp = cp
        self.ac = sc.aircraft.arrays()
        self.weight = sc.aircraft.weight_lb
        self.n_min, self.n_max = sc.aircraft.load_factor_min_g, sc.aircraft.load_factor_max_g
        self.npts = intervals + 1
        self.x = np.linspace(0.0, sc.final_downrange_ft, self.npts)
        self.h = self.x[1] - self.x[0]
        self.ref = sc.terrain.reference(self.x)
        self.phi = phi
        self.ell = ell
        self.nv = 5 * self.npts
        self.weights = np.full(self.npts, self.h)
        self.weights[[0, -1]] = self.h / 2
        self._cache = {}

    def rates(self, z):
        return _node_rates(self.ac, self.weight, z)

    def _objective(self, z, f0, jac):
        """J (scaled) and its gradient: J = int (phi + (1 - phi) ((y - F) / ell)^2) dt/dx dx,
        Eq. (16), trapezoidal in x, plus P_f of the last node for terminal="env"."""
        phi, ell, weights = self.phi, self.ell, self.weights
        dev = (z[:, 0] - self.ref) / ell
        rate = phi + (1.0 - phi) * dev * dev
        obj = weights @ (rate * f0[:, 3])
        gz = weights[:, None] * rate[:, None] * jac[:, 3, :]
        gz[:, 0] += weights * (1.0 - phi) * 2.0 * dev / ell * f0[:, 3] * _VAR_SCALE[0]
        if self.cp is not None:
            price, dprice = _terminal_price(self.cp, self.sc, z[-1])
            obj += price
            gz[-1] += dprice * _VAR_SCALE
        obj /= _TIME_SCALE_S
        return obj, (gz / _TIME_SCALE_S).ravel()

    def _defects(self, z, f0, jac):
        """The trapezoidal defects (scaled) and their Jacobian."""
        intervals, h, nv = self.intervals, self.h, self.nv
        ceq = np.empty((intervals, 3))
        jeq = np.zeros((intervals, 3, nv))
        k = np.arange(intervals)
        for s in range(3):
            ceq[:, s] = (z[1:, s] - z[:-1, s] - h / 2 * (f0[1:, s] + f0[:-1, s])) / _DEFECT_SCALE[s]
            for c in range(5):
                jeq[k, s, 5 * k + c] = -h / 2 * jac[:-1, s, c] / _DEFECT_SCALE[s]
                jeq[k, s, 5 * (k + 1) + c] = -h / 2 * jac[1:, s, c] / _DEFECT_SCALE[s]
            jeq[k, s, 5 * (k + 1) + s] += _VAR_SCALE[s] / _DEFECT_SCALE[s]
            jeq[k, s, 5 * k + s] -= _VAR_SCALE[s] / _DEFECT_SCALE[s]
        return ceq.ravel(), jeq.reshape(3 * intervals, nv)

    def evaluate(self, p):
        """(objective, gradient, defects, their Jacobian, load rows, their Jacobian, n)."""
        npts, nv = self.npts, self.nv
        z = p.reshape(npts, 5) * _VAR_SCALE
        f0 = self.rates(z)
        jac = np.empty((npts, 5, 5))
        for j in range(5):  # central differences in the scaled variables
            zp, zm = z.copy(), z.copy()
            zp[:, j] += 1e-6 * _VAR_SCALE[j]
            zm[:, j] -= 1e-6 * _VAR_SCALE[j]
            jac[:, :, j] = (self.rates(zp) - self.rates(zm)) / 2e-6
        obj, grad = self._objective(z, f0, jac)
        ceq, jeq = self._defects(z, f0, jac)
        load = f0[:, 4]
        jload = np.zeros((npts, nv))
        for c in range(5):
            jload[np.arange(npts), 5 * np.arange(npts) + c] = jac[:, 4, c]
        cin = np.concatenate([self.n_max - load, load - self.n_min]) / _LOAD_SCALE_G
        jin = np.concatenate([-jload, jload]) / _LOAD_SCALE_G
        return obj, grad, ceq, jeq, cin, jin, load

    def get(self, p, i):
        """Item i of :meth:`evaluate` at p (one evaluation per point for SLSQP's callbacks)."""
        key = p.tobytes()
        if key not in self._cache:
            self._cache.clear()
            self._cache[key] = self.evaluate(p)
        return self._cache[key][i]

    def bounds(self, objective):
        """(lo, hi) of the node variables (n, 5), the fixed boundary states included."""
        sc, x, ref, npts = self.sc, self.x, self.ref, self.npts
        lo = np.zeros((npts, 5))
        hi = np.zeros((npts, 5))
        a0 = sc.aircraft.speed_of_sound_fps
        # min-time: y >= F, Eq. (17); tf: above the ground (the environment's ground strike)
        lo[:, 0] = ref if objective == "min-time" else sc.terrain.ground(x)
        hi[:, 0] = ref + 3000.0
        lo[:, 1], hi[:, 1] = 0.2 * a0, 2.0 * a0
        lo[:, 2], hi[:, 2] = -1.0, 1.0
        lo[:, 3], hi[:, 3] = (math.radians(sc.aircraft.alpha_min_deg),
                              math.radians(sc.aircraft.alpha_max_deg))
        lo[:, 4], hi[:, 4] = 0.0, 1.0
        lo[0, :3] = hi[0, :3] = (sc.initial_altitude_ft, sc.initial_speed_fps,
                                 math.radians(sc.initial_flight_path_deg))
        if self.cp is None:
            lo[-1, :3] = hi[-1, :3] = (ref[-1], sc.final_speed_fps,
                                       math.radians(sc.final_flight_path_deg))
        return lo, hi


def _initial_nodes(sc, x, initial):
    """The initial node variables (n, 5): see :func:`solve_collocation`'s ``initial``."""
    if isinstance(initial, str) and initial == "reference":
        return _reference_start(sc, x)
    if isinstance(initial, dict) and "alpha_rad" in initial:
        # a coarser collocation of the same problem (mesh refinement): its nodes interpolated
        return np.stack([np.interp(x, initial["x_ft"], initial[k]) for k in
                         ("altitude_ft", "speed_fps", "flight_path_rad", "alpha_rad", "throttle")],
                        axis=1)
    if initial is None:
        from optimal.solver import solve  # not the package: it imports optimal.resolve

        initial = solve(sc, "tf", length_scale_ft=1.0, verify=False, terminal="exact")
    a = initial.arrays
    return np.stack([np.interp(x, a["x_ft"], a["altitude_ft"]),
                     np.interp(x, a["x_ft"], a["speed_fps"]),
                     np.radians(np.interp(x, a["x_ft"], a["flight_path_deg"])),
                     np.radians(np.interp(x, a["x_ft"], a["alpha_deg"])),
                     np.interp(x, a["x_ft"], a["throttle"])], axis=1)


def solve_collocation(scenario="paper-1", intervals=100, maxiter=300, initial=None,
                      objective="min-time", phi=0.5, length_scale_ft=30.0, terminal="exact",
                      cost_model=None):
    """The optimum by trapezoidal collocation (module docstring); returns a dict.

    ``initial``: None (the TF optimum of :func:`optimal.solve`), ``"reference"`` (an
    independent start, :func:`_reference_start`), a coarser collocation's dict (mesh
    refinement) or an ``OptimalResult``. The dict holds ``cost`` (J + P_f for
    ``terminal="env"``, else J), ``time_of_flight_s``, the node arrays and the load factor.
    """
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if objective not in ("min-time", "tf"):
        raise ValueError(f"objective must be 'min-time' or 'tf', got {objective!r}")
    if objective == "min-time":
        phi = 1.0
    cp = _terminal(sc, terminal, cost_model, phi, length_scale_ft)
    nlp = _Transcription(sc, intervals, phi, float(length_scale_ft), cp)
    lo, hi = nlp.bounds(objective)
    p0 = (np.clip(_initial_nodes(sc, nlp.x, initial), lo, hi) / _VAR_SCALE).ravel()
    from optimal.blas import single_blas_thread

    get = nlp.get
    with single_blas_thread():  # 1.2 s -> 5.5 ms per iteration on a busy machine (optimal.blas)
        res = minimize(lambda p: get(p, 0), p0, jac=lambda p: get(p, 1), method="SLSQP",
                       bounds=list(zip((lo / _VAR_SCALE).ravel(), (hi / _VAR_SCALE).ravel())),
                       constraints=[{"type": "eq", "fun": lambda p: get(p, 2),
                                     "jac": lambda p: get(p, 3)},
                                    {"type": "ineq", "fun": lambda p: get(p, 4),
                                     "jac": lambda p: get(p, 5)}],
                       options={"maxiter": maxiter, "ftol": 1e-9})
    z = res.x.reshape(nlp.npts, 5) * _VAR_SCALE
    out = nlp.evaluate(res.x)
    return {"success": bool(res.success), "message": str(res.message), "nit": int(res.nit),
            "cost": float(out[0] * _TIME_SCALE_S),
            "time_of_flight_s": float(nlp.weights @ nlp.rates(z)[:, 3]),
            "max_defect": float(np.abs(out[2]).max()), "x_ft": nlp.x, "altitude_ft": z[:, 0],
            "speed_fps": z[:, 1], "flight_path_rad": z[:, 2], "alpha_rad": z[:, 3],
            "throttle": z[:, 4], "load_factor_g": out[6], "reference_altitude_ft": nlp.ref}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-1", choices=PAPER_CASES)
    parser.add_argument("--terrain", type=int, default=None,
                        help="index of a test-split terrain (the scenario's start on it)")
    parser.add_argument("--objective", default="min-time", choices=("min-time", "tf"))
    parser.add_argument("--terminal", default="exact", choices=("exact", "env"))
    parser.add_argument("--start", default="solve", choices=("solve", "reference"),
                        help="initial guess: optimal.solve's TF optimum or z = F (independent)")
    parser.add_argument("--intervals", type=int, default=100)
    parser.add_argument("--maxiter", type=int, default=300)
    args = parser.parse_args(argv)
    terrain = None
    if args.terrain is not None:
        from tfenv.generator import TerrainGenerator

        terrain = TerrainGenerator().sample("test", args.terrain)
    sc = get_scenario(args.scenario, terrain=terrain)
    r = solve_collocation(sc, args.intervals, args.maxiter,
                          initial="reference" if args.start == "reference" else None,
                          objective=args.objective, terminal=args.terminal)
    if args.objective == "tf":
        from optimal.solver import solve

        ref = solve(sc, "tf", terminal=args.terminal)
        print(f"collocation J = {r['cost']:.5f} s; optimal.solve priced_cost = "
              f"{ref.priced_cost:.5f} s; solve / collocation - 1 = "
              f"{ref.priced_cost / r['cost'] - 1:+.2e}")
    on = r["throttle"] > 0.5
    switches = r["x_ft"][1:][np.diff(on.astype(int)) != 0]
    print(f"{sc.terrain.name} {args.objective} ({args.terminal}) collocation, "
          f"{args.intervals} intervals: t_f = "
          f"{r['time_of_flight_s']:.3f} s after {r['nit']} iterations ({r['message']}), max defect "
          f"{r['max_defect']:.1e}; throttle switches at {np.round(switches).tolist()} ft; "
          f"n in [{r['load_factor_g'].min():.2f}, {r['load_factor_g'].max():.2f}] g")
    for i in range(0, r["x_ft"].size, max(1, r["x_ft"].size // 50)):
        print(f"x {r['x_ft'][i]:8.0f} ft  y-F {r['altitude_ft'][i] - r['reference_altitude_ft'][i]:7.1f} ft"
              f"  M {r['speed_fps'][i] / 1114.9:.3f}  eta {r['throttle'][i]:.2f}"
              f"  n {r['load_factor_g'][i]:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
