"""The compiled environment step, shared by the single and the vector environment.

One call maps the action to the controls and holds them over the agent's decision interval,
``ep[E_REPEAT]`` physics steps of ``ep[E_DT]``: each physics step applies the g-limiter at its
start, flies (:func:`tfenv.dynamics.advance`) and is priced (:mod:`tfenv.cost`) exactly as a
step of a one-physics-step agent; the decision's reward is the sum of theirs and the decision ends
at the first event. Then it writes the next observation (:func:`tfenv.observation.observe`). The
single environment calls :func:`env_step` once per ``step``; the vector environment calls it for
every aircraft of the batch.
"""

from __future__ import annotations

import math

import numpy as np

from tfenv._jit import njit
from tfenv.aircraft import P_A0, P_ALPHA_MAX, P_ALPHA_MIN, alpha_limits
from tfenv.cost import C_ELL, C_PHI, crash_penalty, terminal_penalty
from tfenv.dynamics import (
    EVENT_ARRIVED,
    EVENT_NONE,
    N_STATE,
    S_DEV,
    S_GAMMA,
    S_T,
    S_V,
    S_X,
    S_Y,
    advance_with_ground,
)
from tfenv.observation import N_FIXED, observe, observe_at

# Slots of the packed episode vector ``ep``.
E_DT = 0  # physics step [s]
E_SUBSTEPS = 1  # RK4 sub-steps per physics step [-]
E_XF = 2  # final downrange [ft]
E_STALL_MACH = 3  # stall limit [-]
E_GAMMA_MAX = 4  # |gamma| limit [rad]
E_CEILING = 5  # altitude ceiling [ft]
E_MAX_DEVIATION = 6  # corridor half-width [ft], 0: off
E_VF = 7  # required final speed [ft/s]
E_GAMMA_F = 8  # required final flight-path angle [rad]
E_YF = 9  # required final altitude F(Xf) [ft]
E_PREVIEW_SPACING = 10  # preview spacing [ft]
E_REPEAT = 11  # physics steps per agent decision, k = decision_interval_s / dt [-]
N_EPISODE = 12

# Slots of the per-step output vector ``out``.
O_REWARD = 0
O_ALPHA = 1  # alpha flown [rad]
O_ETA = 2  # throttle flown [-]
O_PENALTY = 3  # terminal or crash penalty of this step [s of J]
O_ALPHA_COMMANDED = 4  # alpha asked for by the action [rad]
O_GROUND = 5  # G(x) at the end of the step [ft]
N_OUT = 6

#: Returned by env_step for a NaN or infinite action (the state is left untouched).
INVALID_ACTION = -1


@njit(nrt=False)
def action_to_controls(ac, a_alpha, a_throttle):
    """Map clipped actions in [-1, 1] linearly to alpha in [alpha_min, alpha_max] [rad] and eta."""
    p = ac[0]
    lo = p[P_ALPHA_MIN]
    hi = p[P_ALPHA_MAX]
    return lo + 0.5 * (a_alpha + 1.0) * (hi - lo), 0.5 * (a_throttle + 1.0)


@njit(nrt=False)
def controls_to_action(ac, alpha, eta):
    """Inverse of :func:`action_to_controls`."""
    p = ac[0]
    lo = p[P_ALPHA_MIN]
    hi = p[P_ALPHA_MAX]
    return 2.0 * (alpha - lo) / (hi - lo) - 1.0, 2.0 * eta - 1.0


@njit(nrt=False)
def reset_state(s, previous_action, x0, y0, v0, gamma0):
    """Start a flight at x = x0 (0 for the scenario's start), t = 0 with zero cost; the
    'previous action' is neutral."""
    s[S_T] = 0.0
    s[S_X] = x0
    s[S_Y] = y0
    s[S_V] = v0
    s[S_GAMMA] = gamma0
    s[S_DEV] = 0.0
    previous_action[0] = 0.0
    previous_action[1] = 0.0


@njit(nrt=False)
def write_observation(ac, ta, ep, s, previous_action, low, high, obs):
    observe(ac, ta, s, previous_action, ep[E_XF], ep[E_VF], ep[E_YF], ep[E_PREVIEW_SPACING],
            low, high, obs)


@njit(nrt=False)
def reset_episode(ac, ta, ep, s, previous_action, low, high, obs, out, x0, y0, v0, gamma0,
                  ground0):
    """Start an episode at (x0 [ft], y0 [ft], v0 [ft/s], gamma0 [rad]) over the ground G(x0) =
    ``ground0`` [ft]: the state, the first observation and ``out`` (reward and penalty 0, the
    controls of the neutral action). The one reset of the single and the vector environment."""
    reset_state(s, previous_action, x0, y0, v0, gamma0)
    write_observation(ac, ta, ep, s, previous_action, low, high, obs)
    alpha0, eta0 = action_to_controls(ac, 0.0, 0.0)
    out[O_REWARD] = 0.0
    out[O_PENALTY] = 0.0
    out[O_ALPHA] = alpha0
    out[O_ETA] = eta0
    out[O_GROUND] = ground0


#: The per-step ``info`` keys of both environments, in the order of :func:`write_info`'s rows.
INFO_KEYS = ("x_ft", "altitude_ft", "speed_fps", "mach", "flight_path_deg", "alpha_deg",
             "throttle", "time_s", "reference_altitude_ft", "ground_ft", "deviation_ft", "cost",
             "cost_time", "cost_deviation")
N_INFO = len(INFO_KEYS)
_DEG = 180.0 / math.pi


@njit(nrt=False, inline="always")
def write_info(ac, clearance, cp, s, out, table, j):
    """Column j of ``table`` (N_INFO, ...) := the info values of :data:`INFO_KEYS` of a flight
    in state ``s`` after a step (or reset) that wrote ``out``, over a terrain of clearance
    ``clearance`` [ft]: the one info builder of the single and the vector environment."""
    y = s[S_Y]
    ground = out[O_GROUND]
    reference = ground + clearance
    cost_time = cp[C_PHI] * s[S_T]
    cost_deviation = s[S_DEV]
    table[0, j] = s[S_X]
    table[1, j] = y
    table[2, j] = s[S_V]
    table[3, j] = s[S_V] / ac[0][P_A0]
    table[4, j] = s[S_GAMMA] * _DEG
    table[5, j] = out[O_ALPHA] * _DEG
    table[6, j] = out[O_ETA]
    table[7, j] = s[S_T]
    table[8, j] = reference
    table[9, j] = ground
    table[10, j] = y - reference
    table[11, j] = cost_time + cost_deviation
    table[12, j] = cost_time
    table[13, j] = cost_deviation


@njit(nrt=False)
def env_step(ac, ta, cp, ep, s, previous_action, action, low, high, obs, out):
    """Advance one agent decision: ``ep[E_REPEAT]`` physics steps with the action held.

    Returns the event code, or INVALID_ACTION (the state is then left untouched). Each physics
    step is the one-step agent's step exactly (g-limiter at its start, RK4, events, J and the
    penalty); the decision stops at the first event. ``out`` receives the reward (the sum of the
    physics steps' rewards, each minus the increment of J and any penalty), the alpha and throttle
    flown in the last physics step, the penalty, the commanded alpha and the ground there.
    """
    a_alpha = float(action[0])
    a_throttle = float(action[1])
    if not (math.isfinite(a_alpha) and math.isfinite(a_throttle)):
        return INVALID_ACTION
    a_alpha = min(max(a_alpha, -1.0), 1.0)
    a_throttle = min(max(a_throttle, -1.0), 1.0)
    alpha_cmd, eta = action_to_controls(ac, a_alpha, a_throttle)
    phi = cp[C_PHI]
    reward = 0.0
    penalty = 0.0
    alpha = alpha_cmd
    event = EVENT_NONE
    ground = slope = curvature = 0.0
    piece = 0
    for _ in range(int(ep[E_REPEAT])):
        lo, hi = alpha_limits(ac, s[S_Y], s[S_V])  # g-limiter, at the start of the step
        alpha = min(max(alpha_cmd, lo), hi)
        cost_before = phi * s[S_T] + s[S_DEV]
        event, ground, slope, curvature, piece = advance_with_ground(
            ac, ta, phi, cp[C_ELL], s, alpha, eta, ep[E_DT], int(ep[E_SUBSTEPS]), ep[E_XF],
            ep[E_STALL_MACH], ep[E_GAMMA_MAX], ep[E_CEILING], ep[E_MAX_DEVIATION])
        penalty = 0.0
        if event == EVENT_ARRIVED:
            penalty = terminal_penalty(cp, (s[S_V] - ep[E_VF]) / ac[0][P_A0],
                                       s[S_GAMMA] - ep[E_GAMMA_F], s[S_Y] - ep[E_YF])
        elif event != EVENT_NONE:
            penalty = crash_penalty(cp, s[S_X], ep[E_XF])
        reward += -(phi * s[S_T] + s[S_DEV] - cost_before) - penalty
        if event != EVENT_NONE:
            break
    out[O_REWARD] = reward
    out[O_ALPHA] = alpha
    out[O_ETA] = eta
    out[O_PENALTY] = penalty
    out[O_ALPHA_COMMANDED] = alpha_cmd
    out[O_GROUND] = ground
    previous_action[0] = a_alpha
    previous_action[1] = a_throttle
    observe_at(ac, ta, s, previous_action, ep[E_XF], ep[E_VF], ep[E_YF], ep[E_PREVIEW_SPACING],
               low, high, ground, slope, curvature, piece, obs)
    return event


@njit(nrt=False)
def single_step(a_alpha, a_throttle, ac, ta, cp, ep, s, previous_action, low, high, obs, out,
                info):
    """One ``step`` of the single environment: :func:`env_step` of the action (a_alpha,
    a_throttle) and, unless it was invalid, :func:`write_info` into column 0 of ``info``
    (N_INFO, 1). Returns (event code, reward): one compiled call per step."""
    event = env_step(ac, ta, cp, ep, s, previous_action, (a_alpha, a_throttle), low, high, obs,
                     out)
    if event != INVALID_ACTION:
        write_info(ac, ta[2], cp, s, out, info, 0)
    return event, out[O_REWARD]


@njit(nrt=False)
def single_reset(ac, ta, cp, ep, s, previous_action, low, high, obs, out, info, x0, y0, v0, gamma0,
                 ground0):
    """:func:`reset_episode` and :func:`write_info` of the start into column 0 of ``info``
    (the arguments of :func:`single_step` less the action, then the start's)."""
    reset_episode(ac, ta, ep, s, previous_action, low, high, obs, out, x0, y0, v0, gamma0, ground0)
    write_info(ac, ta[2], cp, s, out, info, 0)


def empty_buffers(preview_points: int):
    """Fresh state, previous-action, observation and output buffers for one aircraft."""
    return (np.zeros(N_STATE), np.zeros(2), np.zeros(N_FIXED + preview_points, np.float32),
            np.zeros(N_OUT))
