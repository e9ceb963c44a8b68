"""Mixed splits (tfenv.mixture): the union of several generators' frozen splits, bit for bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tfenv.generator import TerrainGenerator
from tfenv.mixture import TerrainMixture, generator_of
from tfenv.terrain_bank import TerrainBank

DEFAULT, EXTREME = TerrainGenerator(), TerrainGenerator(difficulty="extreme")


def test_a_name_gives_the_generator_or_the_mixture():
    assert generator_of("extreme") == EXTREME
    assert generator_of("default") == DEFAULT
    mix = generator_of("default+extreme")
    assert mix == TerrainMixture((DEFAULT, EXTREME)) and mix.name == "default+extreme"
    assert generator_of(" extreme + default ").generators == (EXTREME, DEFAULT)
    assert generator_of(mix) is mix and generator_of(DEFAULT) is DEFAULT


def test_the_mixture_concatenates_the_splits_bit_for_bit():
    mix = generator_of("default+extreme")
    assert mix.split_size("train") == 20_000 and mix.split_size("test") == 200
    for split, index, generator, own in (("train", 0, DEFAULT, 0), ("train", 9_999, DEFAULT, 9_999),
                                         ("train", 10_000, EXTREME, 0), ("train", 19_999, EXTREME, 9_999),
                                         ("test", 99, DEFAULT, 99), ("test", 100, EXTREME, 0)):
        terrain = mix.sample(split, index)
        assert mix.locate(split, index) == (generator, own)
        assert terrain.fingerprint() == generator.sample(split, own).fingerprint()
    assert mix.sample("test", 107).name == "extreme-test-0007"
    assert mix.clearance_ft == 200.0


@pytest.mark.parametrize("value, match", [
    ("defualt+extreme", r"unknown terrain generator 'defualt\+extreme'.*'default'.*'extreme'"),
    ("extreme+extreme", "names a difficulty twice"),
    ("", "unknown terrain generator ''"),
])
def test_bad_names_are_named(value, match):
    with pytest.raises(ValueError, match=match):
        generator_of(value)


def test_bad_mixtures_and_indices_are_refused():
    with pytest.raises(ValueError, match="at least two"):
        TerrainMixture((DEFAULT,))
    with pytest.raises(ValueError, match="at least two"):
        TerrainMixture(DEFAULT)
    with pytest.raises(ValueError, match="must differ"):
        TerrainMixture((DEFAULT, TerrainGenerator()))
    with pytest.raises(ValueError, match="must be TerrainGenerators"):
        TerrainMixture((DEFAULT, "extreme"))
    with pytest.raises(ValueError, match="share one clearance_ft"):
        TerrainMixture((DEFAULT, TerrainGenerator(difficulty="extreme", clearance_ft=300.0)))
    mix = generator_of("default+extreme")
    with pytest.raises(ValueError,
                       match=r"in \[0, 200\) for split 'test' of the mixture default\+extreme, got 200"):
        mix.sample("test", 200)
    with pytest.raises(ValueError, match="unknown terrain split 'val'"):
        mix.sample("val", 0)


def test_a_random_terrain_env_draws_both_tiers():
    env = gym.make("TerrainFollowRandom-v0", terrain_generator="default+extreme")
    names = []
    for seed in range(24):
        env.reset(seed=seed)
        names.append(env.unwrapped.terrain.name)
    extreme = sum(name.startswith("extreme-") for name in names)
    assert 0 < extreme < len(names)  # 24 draws of a fair coin: both sides (p of failing 1e-7)
    assert env.unwrapped.terrain_generator == generator_of("default+extreme")


def test_the_batched_env_on_a_mixture_equals_the_single_envs(monkeypatch, tmp_path):
    monkeypatch.setenv("TFENV_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(TerrainBank, "_banks", {})
    n, kwargs = 6, dict(terrain_generator="default+extreme", split="test")
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       **kwargs)
    sync = gym.make_vec("TerrainFollowRandom-v0", num_envs=n, vectorization_mode="sync", **kwargs)
    a, _ = vec.reset(seed=5)
    b, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    assert vec.terrains == tuple(e.unwrapped.terrain for e in sync.envs)
    rng = np.random.default_rng(5)
    for _ in range(80):
        action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        for x, y in zip(vec.step(action)[:4], sync.step(action)[:4]):
            np.testing.assert_array_equal(x, y)
    assert vec.terrains == tuple(e.unwrapped.terrain for e in sync.envs)
    bank = TerrainBank.of(generator_of("default+extreme"), "test")
    for index in np.flatnonzero(bank.filled):
        terrain = bank.generator.sample("test", int(index))
        m = int(bank.n_knots[index])
        np.testing.assert_array_equal(bank.knots_ft[index, :m], terrain.arrays().knots_ft)
