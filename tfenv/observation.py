"""The observation vector of the terrain-following environments: layout, bounds, kernel.

Every feature is scaled to order one. Heights use a signed logarithmic scale,
``asinh(d / scale)``: linear within a few scales of zero (so a policy sees a 5 ft tracking error
clearly) and logarithmic beyond (so a 3000 ft error stays bounded). The bounds below hold by
construction; :func:`observe` clips to them as a last guard.

=====  =========================  ===========================================  ==========
index  name                       definition                                   bounds
=====  =========================  ===========================================  ==========
0      deviation                  asinh((y - F(x)) / 50 ft)                    [-12, 12]
1      height_above_ground        asinh((y - G(x)) / 500 ft)                   [-12, 12]
2      mach                       v / a0                                       [0, 4]
3      flight_path                gamma / 60 deg                               [-3, 3]
4      flight_path_minus_slope    (gamma - atan F'(x)) / 60 deg                [-5, 5]
5      curvature_load             asinh(v^2 F''(x) / g) [g]                    [-12, 12]
6      progress                   x / Xf                                       [0, 1]
7      distance_to_go             asinh((Xf - x) / 5000 ft)                    [0, 12]
8      speed_error                (v - vf) / a0                                [-4, 4]
9      final_altitude_error       asinh((y - F(Xf)) / 50 ft)                   [-12, 12]
10     previous_alpha_action      previous action a[0]                         [-1, 1]
11     previous_throttle_action   previous action a[1]                         [-1, 1]
12     altitude                   asinh(y / 5000 ft) (air density, thrust)     [-12, 12]
13+k   preview_k                  asinh((F(x + (k+1) s) - y) / 50 ft)          [-12, 12]
=====  =========================  ===========================================  ==========

k = 0 .. preview_points - 1 and s = preview_spacing_ft.
"""

from __future__ import annotations

import math

import numpy as np

from tfenv._jit import njit
from tfenv.aircraft import P_A0, P_GRAVITY
from tfenv.dynamics import S_GAMMA, S_V, S_X, S_Y
from tfenv.terrain import terrain_eval_from, terrain_piece

__all__ = ["FEATURES", "observation_names", "observation_bounds", "observe", "observe_at"]

DEVIATION_SCALE_FT = 50.0  # scale of the asinh height features [ft]
HEIGHT_SCALE_FT = 500.0  # scale of the height above ground [ft]
DISTANCE_SCALE_FT = 5000.0  # scale of the distance to go [ft]
ALTITUDE_SCALE_FT = 5000.0  # scale of the altitude [ft]
ANGLE_SCALE_RAD = math.radians(60.0)  # scale of the angles [rad]

#: (name, low, high) of the fixed features, in order.
FEATURES = (
    ("deviation", -12.0, 12.0),
    ("height_above_ground", -12.0, 12.0),
    ("mach", 0.0, 4.0),
    ("flight_path", -3.0, 3.0),
    ("flight_path_minus_slope", -5.0, 5.0),
    ("curvature_load", -12.0, 12.0),
    ("progress", 0.0, 1.0),
    ("distance_to_go", 0.0, 12.0),
    ("speed_error", -4.0, 4.0),
    ("final_altitude_error", -12.0, 12.0),
    ("previous_alpha_action", -1.0, 1.0),
    ("previous_throttle_action", -1.0, 1.0),
    ("altitude", -12.0, 12.0),
)
N_FIXED = len(FEATURES)
PREVIEW_BOUND = 12.0


def observation_names(preview_points: int) -> list[str]:
    """Names of the observation entries."""
    return [name for name, _, _ in FEATURES] + [f"preview_{k}" for k in range(preview_points)]


def observation_bounds(preview_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 bounds of the observation."""
    low = np.array([lo for _, lo, _ in FEATURES] + [-PREVIEW_BOUND] * preview_points, np.float32)
    high = np.array([hi for _, _, hi in FEATURES] + [PREVIEW_BOUND] * preview_points, np.float32)
    return low, high


@njit(nrt=False)
def observe(ac, ta, s, previous_action, x_final, final_speed_fps, final_altitude_ft,
            preview_spacing_ft, low, high, obs):
    """Write the observation of state ``s`` into the float32 array ``obs`` (see module table)."""
    x = s[S_X]
    ground, slope, curvature, piece = terrain_eval_from(ta, x, terrain_piece(ta, x))
    observe_at(ac, ta, s, previous_action, x_final, final_speed_fps, final_altitude_ft,
               preview_spacing_ft, low, high, ground, slope, curvature, piece, obs)


@njit(nrt=False)
def observe_at(ac, ta, s, previous_action, x_final, final_speed_fps, final_altitude_ft,
               preview_spacing_ft, low, high, ground, slope, curvature, piece, obs):
    """:func:`observe` with the terrain at x given: (G, G', G'', piece) of
    :func:`tfenv.terrain.terrain_eval_from` (the step has just evaluated it)."""
    p = ac[0]
    x = s[S_X]
    y = s[S_Y]
    v = s[S_V]
    gamma = s[S_GAMMA]
    a0 = p[P_A0]
    clearance = ta[2]
    obs[0] = math.asinh((y - ground - clearance) / DEVIATION_SCALE_FT)
    obs[1] = math.asinh((y - ground) / HEIGHT_SCALE_FT)
    obs[2] = v / a0
    obs[3] = gamma / ANGLE_SCALE_RAD
    obs[4] = (gamma - math.atan(slope)) / ANGLE_SCALE_RAD
    obs[5] = math.asinh(v * v * curvature / p[P_GRAVITY])
    obs[6] = x / x_final
    obs[7] = math.asinh(max(x_final - x, 0.0) / DISTANCE_SCALE_FT)
    obs[8] = (v - final_speed_fps) / a0
    obs[9] = math.asinh((y - final_altitude_ft) / DEVIATION_SCALE_FT)
    obs[10] = previous_action[0]
    obs[11] = previous_action[1]
    obs[12] = math.asinh(y / ALTITUDE_SCALE_FT)
    n = obs.shape[0]
    for k in range(n - N_FIXED):  # the preview points are in increasing x: search from the last
        ahead, _, _, piece = terrain_eval_from(ta, min(x + (k + 1) * preview_spacing_ft, x_final),
                                               piece)
        obs[N_FIXED + k] = math.asinh((ahead + clearance - y) / DEVIATION_SCALE_FT)
    for i in range(n):
        value = obs[i]
        if value < low[i]:
            obs[i] = low[i]
        elif value > high[i]:
            obs[i] = high[i]
