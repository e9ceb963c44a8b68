"""``OptimalPolicy``: fly an optimal solution in ``TerrainFollow-v0`` by feedback on its path.

The policy reads the state from the observation (no access to the environment's internals):
x = progress * Xf, y = F(x) + 50 sinh(obs[deviation]) ft, v = Mach * a0, gamma; see
:mod:`tfenv.observation`. It then

- commands the flight-path rate that the path needs, Eq. (35) (dgamma/dt = v cos^3(gamma_ref)
  z''), plus PD corrections on the altitude and flight-path errors,

  .. math::

      \\dot\\gamma_{cmd} = v\\cos^3\\gamma_{ref}\\, z'' - 2\\zeta\\omega(\\gamma - \\gamma_{ref})
                          - \\omega^2 (y - z(x)) / v,

  with the path quantities taken half a step ahead (the action is held for dt);
- solves Eq. (4) for the alpha that gives this rate at the actual state (Eq. (37) with the
  correction terms), by the same safeguarded Newton as the optimizer
  (:func:`optimal.inverse_dynamics.solve_alpha`);
- sets the throttle to the solution's schedule eta(x) averaged over the x-interval the step will
  cover, so a bang-bang switch inside a step is flown as the right fraction of full thrust.

Because the environment's reward is -dJ with J of Eq. (16), the episode return of this policy is
directly comparable with -J* of the solution, provided the solution was computed with the
environment's phi and length scale (0.5 and 30 ft by default).
"""

from __future__ import annotations

import math

import numpy as np

from optimal.inverse_dynamics import solve_alpha, spline_eval
from optimal.spline import DeviationSpline
from tfenv.aircraft import alpha_limits
from tfenv.observation import ANGLE_SCALE_RAD, DEVIATION_SCALE_FT, observation_names
from tfenv.scenarios import Scenario, get_scenario
from tfenv.stepper import controls_to_action
from tfenv.terrain import terrain_eval

__all__ = ["OptimalPolicy"]


class OptimalPolicy:
    """Track an :class:`optimal.OptimalResult` in the environment (SB3-style ``predict``).

    Parameters
    ----------
    solution : OptimalResult
        The trajectory to fly (its altitude nodes and throttle schedule).
    scenario : Scenario, optional
        The scenario it was solved for; default ``get_scenario(solution.scenario)``. Must match
        the environment's terrain and aircraft.
    dt_s : float
        The environment's agent step [s] (0.1 by default in TerrainFollow-v0).
    bandwidth_rad_s, damping : float
        omega and zeta of the altitude-error dynamics (defaults 3 rad/s and 0.9).
    """

    def __init__(self, solution, scenario: Scenario | None = None, dt_s: float = 0.1,
                 bandwidth_rad_s: float = 3.0, damping: float = 0.9):
        self.solution = solution
        self.scenario = scenario if scenario is not None else get_scenario(solution.scenario)
        self.ac = self.scenario.aircraft.arrays()
        self.ta = self.scenario.terrain.arrays()
        self.xf = self.scenario.final_downrange_ft
        self.a0 = self.scenario.aircraft.speed_of_sound_fps
        self.dt = float(dt_s)
        self.omega = float(bandwidth_rad_s)
        self.zeta = float(damping)
        nodes = np.asarray(solution.node_x_ft, dtype=float)
        dev = np.asarray(solution.node_deviation_ft, dtype=float)
        terrain = self.scenario.terrain
        if "node_end_slopes" in solution.parameters:  # the spline's own end slopes
            slopes = np.asarray(solution.parameters["node_end_slopes"], dtype=float)
        else:  # a result saved before terminal="env": the scenario's terminal conditions
            slopes = np.array([
                math.tan(math.radians(self.scenario.initial_flight_path_deg))
                - float(terrain.reference(0.0, 1)),
                math.tan(math.radians(self.scenario.final_flight_path_deg))
                - float(terrain.reference(self.xf, 1))])
        spline = DeviationSpline(nodes, dev[0], slopes[0], dev[-1], slopes[1])
        self._knots = spline.nodes_ft
        self._coeffs = spline.coefficients(dev[1:-1])
        tx = np.asarray(solution.throttle_x_ft, dtype=float)
        tv = np.asarray(solution.throttle_values, dtype=float)
        self._tx = tx
        # cumulative integral of eta(x) at the schedule points (trapezoids are exact)
        self._cum = np.concatenate([[0.0], np.cumsum(0.5 * (tv[1:] + tv[:-1]) * np.diff(tx))])
        self._tv = tv
        names = observation_names(0)
        self._i_dev = names.index("deviation")
        self._i_mach = names.index("mach")
        self._i_gamma = names.index("flight_path")
        self._i_progress = names.index("progress")
        self._alpha = 0.0

    # ------------------------------------------------------------------ the path
    def path(self, x):
        """z, z', z'' of the solution's path at x [ft]."""
        d, d1, d2 = spline_eval(self._knots, self._coeffs, x)
        g, g1, g2 = terrain_eval(self.ta, x)
        return g + self.ta[2] + d, g1 + d1, g2 + d2

    def _throttle_integral(self, x):
        x = min(max(x, self._tx[0]), self._tx[-1])
        k = int(np.searchsorted(self._tx, x, side="right") - 1)
        k = min(max(k, 0), self._tx.size - 2)
        width = self._tx[k + 1] - self._tx[k]
        if width <= 0:
            return self._cum[k]
        s = x - self._tx[k]
        slope = (self._tv[k + 1] - self._tv[k]) / width
        return self._cum[k] + s * (self._tv[k] + 0.5 * slope * s)

    def throttle(self, x_start, x_end):
        """Mean of the scheduled eta(x) over [x_start, x_end]."""
        if x_end - x_start < 1e-9:
            return float(np.interp(x_start, self._tx, self._tv))
        return (self._throttle_integral(x_end) - self._throttle_integral(x_start)) / (x_end - x_start)

    # ------------------------------------------------------------------ control
    def state_from_observation(self, obs):
        """(x [ft], y [ft], v [ft/s], gamma [rad]) decoded from one observation."""
        obs = np.asarray(obs, dtype=float)
        x = float(obs[self._i_progress]) * self.xf
        deviation = DEVIATION_SCALE_FT * math.sinh(float(obs[self._i_dev]))
        ground = terrain_eval(self.ta, x)[0]
        return (x, ground + self.ta[2] + deviation, float(obs[self._i_mach]) * self.a0,
                float(obs[self._i_gamma]) * ANGLE_SCALE_RAD)

    def controls(self, x, y, v, gamma):
        """(alpha [rad], eta [-]) for the state."""
        dx = v * math.cos(gamma) * self.dt
        eta = self.throttle(x, min(x + dx, self.xf))
        # path and errors half a step ahead
        xm = min(x + 0.5 * dx, self.xf)
        ym = y + 0.5 * self.dt * v * math.sin(gamma)
        z, zp, zpp = self.path(xm)
        gamma_ref = math.atan(zp)
        cg = math.cos(gamma_ref)
        rate = (v * cg ** 3 * zpp - 2.0 * self.zeta * self.omega * (gamma - gamma_ref)
                - self.omega ** 2 * (ym - z) * cg / v)
        alpha, _ = solve_alpha(self.ac, y, v, gamma, eta, rate, self._alpha)
        lo, hi = alpha_limits(self.ac, y, v)
        alpha = min(max(alpha, lo), hi)
        self._alpha = alpha
        return alpha, eta

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's signature: (action, state). Accepts one observation or a batch."""
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        actions = np.empty((batch.shape[0], 2), dtype=np.float32)
        for i, row in enumerate(batch):
            alpha, eta = self.controls(*self.state_from_observation(row))
            actions[i] = controls_to_action(self.ac, alpha, eta)
        return (actions[0] if single else actions), state


def fly_in_env(policy: OptimalPolicy, env, seed: int = 0) -> dict:
    """Fly one episode of ``env`` with the policy; return its return and the final ``info``."""
    obs, info = env.reset(seed=seed)
    total = 0.0
    steps = 0
    while True:
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        if terminated or truncated:
            break
    return {"return": total, "steps": steps, "info": info}
