"""terrain_difficulty and the difficulty presets of TerrainGenerator."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import tfenv  # noqa: F401
from tfenv.generator import (
    DIFFICULTIES,
    TerrainDifficulty,
    TerrainGenerator,
    flyability_bounds,
    terrain_difficulty,
)
from tfenv.terrain import Terrain


def test_difficulty_fields_are_the_documented_ratios():
    terrain = TerrainGenerator().sample("train", 3)
    d = terrain_difficulty(terrain)
    assert isinstance(d, TerrainDifficulty)
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.score = 0.0
    slope, curvature = flyability_bounds()
    assert d.max_slope_ratio == pytest.approx(terrain.max_slope() / slope, rel=1e-12)
    assert d.max_curvature_ratio == pytest.approx(terrain.max_curvature() / curvature, rel=1e-12)
    grid = np.linspace(0, terrain.length_ft, 100_001)
    assert d.relief_ft == pytest.approx(np.ptp(terrain.ground(grid)), abs=0.5)
    expected = (min(d.max_slope_ratio, 1) + min(d.max_curvature_ratio, 1)
                + min(d.relief_ft / 2000.0, 1)) / 3
    assert d.score == pytest.approx(expected)


def test_flat_ground_scores_zero_and_a_cliff_scores_one():
    x = np.linspace(0, 60_000, 13)
    assert terrain_difficulty(Terrain(x, np.full(13, 50.0))).score == 0.0
    cliff = terrain_difficulty(Terrain(x, np.where(x > 30_000, 5000.0, 0.0)))
    assert cliff.score == 1.0 and cliff.max_slope_ratio > 1 and cliff.max_curvature_ratio > 1


def test_presets_order_the_difficulty():
    medians = {}
    for name in (None, *DIFFICULTIES):
        generator = TerrainGenerator(difficulty=name)
        medians[name] = np.median([terrain_difficulty(generator.sample("train", i)).score
                                   for i in range(30)])
    assert medians["easy"] < medians["medium"] < medians[None] < medians["hard"]


def test_difficulty_splits_are_frozen_and_disjoint_from_the_default_ones():
    fingerprints = {}
    for name in (None, *DIFFICULTIES):
        generator = TerrainGenerator(difficulty=name)
        for split in ("train", "test"):
            fingerprints[(name, split)] = {generator.sample(split, i).fingerprint() for i in range(40)}
    keys = list(fingerprints)
    for a in range(len(keys)):
        assert len(fingerprints[keys[a]]) == 40
        for b in range(a + 1, len(keys)):
            assert not fingerprints[keys[a]] & fingerprints[keys[b]], (keys[a], keys[b])
    again = TerrainGenerator(difficulty="hard").sample("test", 5)
    assert again == TerrainGenerator(difficulty="hard").sample("test", 5)
    assert again.name == "hard-test-0005"


def test_preset_terrains_stay_within_their_multiple_of_the_bounds():
    slope, curvature = flyability_bounds()
    for name, (_, fraction, _, _) in DIFFICULTIES.items():
        for i in range(10):
            t = TerrainGenerator(difficulty=name).sample("test", i)
            limit = max(fraction, 1.0) * (1 + 1e-9)
            assert t.max_slope() <= limit * slope and t.max_curvature() <= limit * curvature


@pytest.mark.parametrize("kwargs, match", [
    ({"difficulty": "brutal"}, "difficulty must be one of"),
    ({"difficulty": "easy", "relief_ft": (10.0, 20.0)}, "not both"),
    ({"bound_fraction": 0.0}, "bound_fraction"),
    ({"bound_fraction": 10.5}, "bound_fraction"),
    ({"bound_fraction": float("nan")}, "bound_fraction"),
])
def test_bad_generator_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TerrainGenerator(**kwargs)


@pytest.mark.parametrize("name", ["easy", "extreme"])
def test_envs_fly_a_difficulty_split(name):
    generator = TerrainGenerator(difficulty=name)
    env = gym.make("TerrainFollowRandom-v0", terrain_generator=generator, split="test")
    env.reset(seed=1)
    assert env.unwrapped.terrain.name.startswith(f"{name}-test-")
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       terrain_generator=generator, split="test")
    vec.reset(seed=1)
    assert vec.terrains[0] == env.unwrapped.terrain
    obs = vec.step(np.zeros((2, 2), np.float32))[0]
    assert np.isfinite(obs).all()


def test_a_difficulty_name_stands_for_its_generator_in_both_envs():
    # as a YAML file's env_kwargs give it (baselines/hyperparams/ppo-extreme.yml)
    env = gym.make("TerrainFollowRandom-v0", terrain_generator="extreme", split="test")
    env.reset(seed=1)
    named = env.unwrapped.terrain
    assert env.unwrapped.terrain_generator == TerrainGenerator(difficulty="extreme")
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       terrain_generator="extreme", split="test")
    vec.reset(seed=1)
    assert vec.terrains[0] == named and named.name.startswith("extreme-test-")
    with pytest.raises(ValueError, match=r"unknown terrain generator 'extrem'.*'extreme'"):
        gym.make("TerrainFollowRandom-v0", terrain_generator="extrem")
