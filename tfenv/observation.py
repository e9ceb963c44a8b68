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

k = 0 .. preview_points - 1 and s = preview_spacing_ft. :func:`decode` reads an observation back
into these quantities in physical units (:class:`Observation`): policies use it rather than
indices and scales.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tfenv._jit import njit
from tfenv.aircraft import P_A0, P_GRAVITY
from tfenv.dynamics import S_GAMMA, S_V, S_X, S_Y
from tfenv.lanes import LANES, asinh_lanes, lane_buffer
from tfenv.terrain import terrain_eval_from, terrain_piece

__all__ = ["FEATURES", "Observation", "decode", "observation_names", "observation_bounds", "observe",
           "observe_at"]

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
#: The fixed features on the asinh scale, in the order :func:`observe_at` passes them to asinh.
_ASINH_FIXED_INDEX = (0, 1, 5, 7, 9, 12)
_N_ASINH_FIXED = len(_ASINH_FIXED_INDEX)
PREVIEW_BOUND = 12.0


def observation_names(preview_points: int) -> list[str]:
    """Names of the observation entries."""
    return [name for name, _, _ in FEATURES] + [f"preview_{k}" for k in range(preview_points)]


def observation_bounds(preview_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 bounds of the observation."""
    low = np.array([lo for _, lo, _ in FEATURES] + [-PREVIEW_BOUND] * preview_points, np.float32)
    high = np.array([hi for _, _, hi in FEATURES] + [PREVIEW_BOUND] * preview_points, np.float32)
    return low, high


class Observation(NamedTuple):
    """One observation in physical units (:func:`decode`), a field per row of the module table.

    The inverse of :func:`observe` up to the float32 rounding of the observation and its clipping
    to the bounds (a height error beyond ~4e6 ft, say). F is the reference (ground + clearance),
    G the ground, Xf the final downrange, vf and a0 the required final speed and the speed of
    sound.
    """

    deviation_ft: float  # y - F(x)
    height_above_ground_ft: float  # y - G(x)
    mach: float  # v / a0
    flight_path_rad: float  # gamma
    flight_path_minus_slope_rad: float  # gamma - atan F'(x)
    curvature_load_g: float  # v^2 F''(x) / g [g]
    progress: float  # x / Xf
    distance_to_go_ft: float  # Xf - x
    speed_error_mach: float  # (v - vf) / a0
    final_altitude_error_ft: float  # y - F(Xf)
    previous_alpha_action: float  # the previous action's a[0], in [-1, 1]
    previous_throttle_action: float  # the previous action's a[1], in [-1, 1]
    altitude_ft: float  # y
    preview_ft: tuple[float, ...]  # F(x + (k + 1) s) - y, k = 0 .. preview_points - 1


def decode(obs) -> Observation:
    """The :class:`Observation` of one observation vector (float32 or float64, 13 + k entries)."""
    o = [float(value) for value in obs]
    if len(o) < N_FIXED:
        raise ValueError(f"an observation has at least {N_FIXED} entries, got {len(o)}")
    return Observation(
        deviation_ft=DEVIATION_SCALE_FT * math.sinh(o[0]),
        height_above_ground_ft=HEIGHT_SCALE_FT * math.sinh(o[1]),
        mach=o[2],
        flight_path_rad=o[3] * ANGLE_SCALE_RAD,
        flight_path_minus_slope_rad=o[4] * ANGLE_SCALE_RAD,
        curvature_load_g=math.sinh(o[5]),
        progress=o[6],
        distance_to_go_ft=DISTANCE_SCALE_FT * math.sinh(o[7]),
        speed_error_mach=o[8],
        final_altitude_error_ft=DEVIATION_SCALE_FT * math.sinh(o[9]),
        previous_alpha_action=o[10],
        previous_throttle_action=o[11],
        altitude_ft=ALTITUDE_SCALE_FT * math.sinh(o[12]),
        preview_ft=tuple(DEVIATION_SCALE_FT * math.sinh(v) for v in o[N_FIXED:]),
    )


@njit(nrt=False)
def observe(ac, ta, s, previous_action, x_final, final_speed_fps, final_altitude_ft,
            preview_spacing_ft, low, high, obs):
    """Write the observation of state ``s`` into the float32 array ``obs`` (see module table)."""
    x = s[S_X]
    ground, slope, curvature, piece = terrain_eval_from(ta, x, terrain_piece(ta, x))
    observe_at(ac, ta, s, previous_action, x_final, final_speed_fps, final_altitude_ft,
               preview_spacing_ft, low, high, ground, slope, curvature, piece, obs)


@njit(nrt=False, inline="always")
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
    obs[2] = v / a0
    obs[3] = gamma / ANGLE_SCALE_RAD
    obs[4] = (gamma - math.atan(slope)) / ANGLE_SCALE_RAD
    obs[6] = x / x_final
    obs[8] = (v - final_speed_fps) / a0
    obs[10] = previous_action[0]
    obs[11] = previous_action[1]
    # The asinh features, the six fixed ones first and then the preview points, go through
    # tfenv.lanes LANES at a time: vector instructions instead of a libm call per value.
    lanes = lane_buffer()
    lanes[0] = (y - ground - clearance) / DEVIATION_SCALE_FT
    lanes[1] = (y - ground) / HEIGHT_SCALE_FT
    lanes[2] = v * v * curvature / p[P_GRAVITY]
    lanes[3] = max(x_final - x, 0.0) / DISTANCE_SCALE_FT
    lanes[4] = (y - final_altitude_ft) / DEVIATION_SCALE_FT
    lanes[5] = y / ALTITUDE_SCALE_FT
    n = obs.shape[0]
    total = _N_ASINH_FIXED + n - N_FIXED  # asinh values of this observation
    first = 0  # value of lanes[0] in 0 .. total - 1
    while first < total:
        count = min(LANES, total - first)
        for j in range(count, LANES):
            lanes[j] = 0.0
        for j in range(max(_N_ASINH_FIXED - first, 0), count):  # the preview points, in
            k = first + j - _N_ASINH_FIXED  # increasing x: each search starts from the last piece
            ahead, _, _, piece = terrain_eval_from(
                ta, min(x + (k + 1) * preview_spacing_ft, x_final), piece)
            lanes[j] = (ahead + clearance - y) / DEVIATION_SCALE_FT
        asinh_lanes(lanes)
        for j in range(count):
            q = first + j
            obs[_ASINH_FIXED_INDEX[q] if q < _N_ASINH_FIXED else N_FIXED + q - _N_ASINH_FIXED] = lanes[j]
        first += LANES
    for i in range(n):
        value = obs[i]
        if value < low[i]:
            obs[i] = low[i]
        elif value > high[i]:
            obs[i] = high[i]
