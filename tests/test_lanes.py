"""tfenv.lanes: the vectorizable asinh of the observation, against the C library's."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from tfenv.lanes import LANES, asinh, asinh_lanes, lane_buffer


@numba.njit(cache=False)
def _asinh_all(values):
    out = np.empty_like(values)
    for i in range(values.shape[0]):
        out[i] = asinh(values[i])
    return out


@numba.njit(cache=False)
def _asinh_in_lanes(values):
    """asinh of ``values`` (a multiple of LANES long) through the stack buffer, LANES at once."""
    out = np.empty_like(values)
    buffer = lane_buffer()
    for first in range(0, values.shape[0], LANES):
        for j in range(LANES):
            buffer[j] = values[first + j]
        asinh_lanes(buffer)
        for j in range(LANES):
            out[first + j] = buffer[j]
    return out


def _values(n=200_000, seed=0):
    rng = np.random.default_rng(seed)
    signs = rng.choice([-1.0, 1.0], n)
    return np.concatenate([
        rng.normal(0.0, 1.0, n),
        rng.normal(0.0, 1e-3, n),
        rng.uniform(-40.0, 40.0, n),
        signs * 10.0 ** rng.uniform(-300.0, 300.0, n),
        signs * 10.0 ** rng.uniform(-10.0, 10.0, n),
    ])


def test_asinh_is_within_one_ulp_of_the_c_library():
    values = _values()
    expected = np.array([math.asinh(v) for v in values])
    got = _asinh_all(values)
    nonzero = expected != 0.0
    ulps = np.abs(got[nonzero] - expected[nonzero]) / np.spacing(np.abs(expected[nonzero]))
    assert ulps.max() <= 1.0
    assert np.mean(got == expected) > 0.9  # most values equal bit for bit
    # what the observation keeps: float32; at most a few in a million differ by one float32 ulp
    mismatched = got.astype(np.float32) != expected.astype(np.float32)
    assert mismatched.sum() <= 5
    gap = np.abs(got[mismatched].astype(np.float32).astype(np.float64)
                 - expected[mismatched].astype(np.float32).astype(np.float64))
    assert np.all(gap <= np.spacing(np.abs(expected[mismatched]).astype(np.float32)))


@pytest.mark.parametrize("x", [0.0, -0.0, math.inf, -math.inf, 5e-324, -5e-324, 1e-310, 1e-20,
                               -3.7e-9, 0.5, -2.0, 1e149, 1e150, -1e151, 1e308, -1.7976931348623157e308])
def test_asinh_special_values_are_the_c_librarys(x):
    got = float(_asinh_all(np.array([x]))[0])
    expected = math.asinh(x)
    assert math.copysign(1.0, got) == math.copysign(1.0, expected)  # -0.0 keeps its sign
    if math.isinf(expected) or expected == 0.0:
        assert got == expected
    else:
        assert abs(got - expected) <= np.spacing(abs(expected))


def test_asinh_of_nan_is_nan():
    assert math.isnan(_asinh_all(np.array([math.nan]))[0])


def test_the_lanes_give_the_scalar_asinh_bit_for_bit():
    values = _values(n=4_000, seed=1)
    values = values[: values.size // LANES * LANES]
    assert np.array_equal(_asinh_in_lanes(values), _asinh_all(values))


def test_the_plain_python_asinh_gives_the_compiled_numbers():
    values = _values(n=300, seed=2)
    code = ("import sys, numpy as np; from tfenv.lanes import asinh; "
            "values = np.frombuffer(bytes.fromhex(sys.argv[1])); "
            "print(np.array([asinh(float(v)) for v in values]).tobytes().hex())")
    plain = subprocess.run([sys.executable, "-c", code, values.tobytes().hex()], capture_output=True,
                           text=True, env={"NUMBA_DISABLE_JIT": "1", "PATH": "/usr/bin:/bin"},
                           check=True, cwd=Path(__file__).parent)
    got = np.frombuffer(bytes.fromhex(plain.stdout.strip()))
    assert np.array_equal(got, _asinh_all(values))


@pytest.mark.parametrize("preview_points", [0, 9, 10, 11, 30])
def test_the_observation_uses_the_lanes_on_every_asinh_feature(preview_points):
    """observe's 6 asinh features and its preview points equal math.asinh's to float32 (the
    reference formula of the observation table): one lane pass (0, 9, 10 preview points), a
    pass and one value (11), three passes (30)."""
    import gymnasium as gym

    import tfenv  # noqa: F401
    from tfenv import stepper
    from tfenv.observation import decode

    env = gym.make("TerrainFollow-v0", preview_points=preview_points)
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if terminated or truncated:
            break
        u = env.unwrapped
        y, x = info["altitude_ft"], info["x_ft"]
        ground, reference = info["ground_ft"], info["reference_altitude_ft"]
        expected = {0: math.asinh((y - reference) / 50.0), 1: math.asinh((y - ground) / 500.0),
                    12: math.asinh(y / 5000.0)}
        for i, value in expected.items():
            assert abs(float(obs[i]) - value) <= 2 * np.spacing(np.float32(abs(value)))
        preview = decode(obs).preview_ft
        assert len(preview) == preview_points
        x_final = float(u._ep[stepper.E_XF])
        for k, ahead in enumerate(preview):
            f = u.reference_altitude_ft(min(x + (k + 1) * u.preview_spacing_ft, x_final))
            assert ahead == pytest.approx(f - y, rel=1e-5, abs=1e-3)
        checked += 1
    assert checked > 10
