"""Training aids: start-state curriculum, residual action, and their evaluation policies."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import tfenv  # noqa: F401
from baselines.aids import RandomStarts, ResidualClassical, ResidualPolicy, classical_for
from baselines.rollout import rollout


def test_random_starts_cover_the_paper_cases_and_are_seeded():
    env = RandomStarts(gym.make("TerrainFollow-v0"))
    starts = []
    for seed in range(20):
        _, info = env.reset(seed=seed)
        starts.append((info["altitude_ft"] - info["reference_altitude_ft"], info["mach"]))
    heights, machs = np.array(starts).T
    assert 0 <= heights.min() and heights.max() <= 300
    assert 0.5 <= machs.min() and machs.max() <= 1.45
    _, again = env.reset(seed=3)
    assert again["mach"] == starts[3][1]


class _Zero:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(2, dtype=np.float32), state


def test_zero_residual_flies_the_classical_controller():
    env = gym.make("TerrainFollow-v0", scenario="paper-3")
    classical = rollout(env, classical_for(env), seed=0)
    residual = rollout(env, ResidualPolicy(_Zero(), classical_for(env), 0.3), seed=0)
    assert residual.cost == classical.cost and residual.event == "arrived"
    wrapped = ResidualClassical(gym.make("TerrainFollow-v0", scenario="paper-3"))
    assert rollout(wrapped, _Zero(), seed=0).cost == classical.cost
