"""The cost of SPEC section 5, shared by the environment and the optimizer.

.. math::

    J = \\phi\\, t_f + (1 - \\phi) \\int_0^{t_f} \\left(\\frac{y - F(x)}{\\ell}\\right)^2 dt,
    \\qquad 0 \\le \\phi \\le 1,

Eq. (16) of Lu & Pierson (1995), written in seconds with an explicit deviation length scale
:math:`\\ell`. The environment integrates :func:`deviation_rate` with its RK4 step and adds
:func:`time_rate` exactly; the optimizer integrates :func:`running_cost_rate` along x. Both import
this module, so there is one cost.

The environment adds two documented penalties that are not part of J (``info`` reports them
apart): :func:`terminal_penalty` on arrival for missing the terminal conditions (14), (45), and
:func:`crash_penalty` for every other episode end.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tfenv._jit import njit

__all__ = [
    "CostModel",
    "validate_phi",
    "validate_length_scale",
    "time_rate",
    "deviation_rate",
    "running_cost_rate",
    "terminal_penalty",
    "crash_penalty",
]

# Slots of the packed cost vector ``CostModel.arrays()``.
C_PHI = 0
C_ELL = 1
C_TOL_MACH = 2
C_TOL_GAMMA = 3  # [rad]
C_TOL_ALTITUDE = 4  # [ft]
C_TERMINAL_WEIGHT = 5
C_CRASH_BASE = 6
C_CRASH_DISTANCE = 7
C_CRASH_REFERENCE_SPEED = 8  # [ft/s]
N_COST = 9


def validate_phi(phi) -> float:
    """Check the time weight phi of Eq. (16); return it as a float."""
    try:
        value = float(phi)
    except (TypeError, ValueError):
        raise ValueError(f"phi must be a number in [0, 1], got {phi!r}") from None
    if not (0.0 <= value <= 1.0):  # also rejects NaN
        raise ValueError(f"phi must be in [0, 1], got {phi!r}")
    return value


def validate_length_scale(length_scale_ft) -> float:
    """Check the deviation length scale ell [ft]; return it as a float."""
    try:
        value = float(length_scale_ft)
    except (TypeError, ValueError):
        raise ValueError(f"length_scale_ft must be a positive number, got {length_scale_ft!r}") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f"length_scale_ft must be > 0 and finite, got {length_scale_ft!r}")
    return value


@dataclasses.dataclass(frozen=True)
class CostModel:
    """The cost J (SPEC section 5) and the environment's penalties, as data.

    Parameters
    ----------
    phi : float
        Weight of the flight time, 0 <= phi <= 1 (Eq. (16)). 0.5 in the paper's TF cases.
    length_scale_ft : float
        Deviation length scale ell [ft]; 1 ft reproduces the paper, 30 ft is the environment's
        default (SPEC section 8).
    terminal_tolerance_mach : float
        Speed miss at arrival that costs nothing [Mach]. Default 0.01 (11.1 ft/s).
    terminal_tolerance_gamma_deg : float
        Flight-path angle miss at arrival that costs nothing [deg]. Default 1.
    terminal_tolerance_altitude_ft : float
        Altitude miss y(Xf) - F(Xf) that costs nothing [ft]. Default 10.
    terminal_weight : float
        Cost per squared tolerance beyond the tolerance [s]. Default 10.
    crash_penalty : float
        Fixed part of the penalty of a non-arrival [s of J]. Default 1000.
    crash_penalty_per_distance : float
        Part of that penalty proportional to the fraction of Xf still to go. Default 3000.
    crash_reference_speed_fps : float
        Speed [ft/s] at which the penalty prices the rest of the flight at the deviation of the
        crash. Default 557.45 ft/s (Mach 0.5).
    """

    phi: float = 0.5
    length_scale_ft: float = 30.0
    terminal_tolerance_mach: float = 0.01
    terminal_tolerance_gamma_deg: float = 1.0
    terminal_tolerance_altitude_ft: float = 10.0
    terminal_weight: float = 10.0
    crash_penalty: float = 1000.0
    crash_penalty_per_distance: float = 3000.0
    crash_reference_speed_fps: float = 0.5 * 1114.9

    def __post_init__(self):
        object.__setattr__(self, "phi", validate_phi(self.phi))
        object.__setattr__(self, "length_scale_ft", validate_length_scale(self.length_scale_ft))
        for name in ("terminal_tolerance_mach", "terminal_tolerance_gamma_deg",
                     "terminal_tolerance_altitude_ft", "crash_reference_speed_fps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"CostModel.{name} must be > 0, got {value!r}")
        for name in ("terminal_weight", "crash_penalty", "crash_penalty_per_distance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"CostModel.{name} must be >= 0, got {value!r}")

    def arrays(self) -> np.ndarray:
        """The packed form for the compiled kernels."""
        c = np.zeros(N_COST)
        c[C_PHI] = self.phi
        c[C_ELL] = self.length_scale_ft
        c[C_TOL_MACH] = self.terminal_tolerance_mach
        c[C_TOL_GAMMA] = math.radians(self.terminal_tolerance_gamma_deg)
        c[C_TOL_ALTITUDE] = self.terminal_tolerance_altitude_ft
        c[C_TERMINAL_WEIGHT] = self.terminal_weight
        c[C_CRASH_BASE] = self.crash_penalty
        c[C_CRASH_DISTANCE] = self.crash_penalty_per_distance
        c[C_CRASH_REFERENCE_SPEED] = self.crash_reference_speed_fps
        return c

    def total(self, time_s, deviation_cost):
        """J = phi t + deviation part, for a time [s] and an integrated deviation cost."""
        return self.phi * time_s + deviation_cost


@njit
def time_rate(phi):
    """dJ/dt of the time term, phi [1]."""
    return phi


@njit
def deviation_rate(deviation_ft, phi, length_scale_ft):
    """dJ/dt of the deviation term, (1 - phi) ((y - F) / ell)^2 [1], Eq. (16)."""
    r = deviation_ft / length_scale_ft
    return (1.0 - phi) * r * r


@njit
def running_cost_rate(deviation_ft, phi, length_scale_ft):
    """dJ/dt = phi + (1 - phi) ((y - F) / ell)^2 [1], the integrand of Eq. (16)."""
    return time_rate(phi) + deviation_rate(deviation_ft, phi, length_scale_ft)


@njit
def _excess(error, tolerance):
    e = abs(error) / tolerance - 1.0
    return e * e if e > 0.0 else 0.0


@njit
def terminal_penalty(cp, mach_error, gamma_rad, altitude_error_ft):
    """Penalty for missing the terminal conditions (14), (45) at arrival [s of J].

    .. math:: P_f = w \\sum_i \\max\\left(0, \\frac{|e_i|}{\\tau_i} - 1\\right)^2

    over the Mach, flight-path angle and altitude errors e_i with tolerances tau_i: zero inside
    the tolerances, quadratic beyond (a 10-tolerance speed miss costs 810 s with w = 10).
    """
    return cp[C_TERMINAL_WEIGHT] * (
        _excess(mach_error, cp[C_TOL_MACH])
        + _excess(gamma_rad, cp[C_TOL_GAMMA])
        + _excess(altitude_error_ft, cp[C_TOL_ALTITUDE])
    )


@njit
def crash_penalty(cp, x_ft, x_final_ft, deviation_ft):
    """Penalty for an episode that ends before x = Xf [s of J].

    .. math::

        P_c = P_0 + P_1 \\left(1 - \\frac{x}{X_f}\\right)
              + \\frac{X_f - x}{v_{ref}} \\left(\\phi + (1 - \\phi)\\frac{(y - F)^2}{\\ell^2}\\right)

    The last term is what flying the remaining distance at the crash's deviation and the
    reference speed (Mach 0.5) would cost, so ending the flight early never beats carrying on
    like that; the first two terms make it strictly worse (with ell = 30 ft a fixed 1000 alone let
    PPO learn to crash on purpose).
    """
    to_go = max(x_final_ft - x_ft, 0.0)
    return (
        cp[C_CRASH_BASE]
        + cp[C_CRASH_DISTANCE] * to_go / x_final_ft
        + to_go / cp[C_CRASH_REFERENCE_SPEED] * running_cost_rate(deviation_ft, cp[C_PHI], cp[C_ELL])
    )
