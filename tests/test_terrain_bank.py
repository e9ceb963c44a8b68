"""The terrain bank packs the frozen splits bit for bit; the splits themselves stay frozen."""

from __future__ import annotations

import numpy as np
import pytest

from tfenv.generator import TerrainGenerator
from tfenv.terrain_bank import TerrainBank

#: Fingerprint prefixes of terrains of the frozen splits (GENERATOR_VERSION 1), recorded before
#: the bank and the difficulty settings were added: any change to the splits fails here.
FROZEN = [
    ("train", 0, "9c8c73938ed3fe95cd63b9f911ddfb12"),
    ("train", 42, "c8cec43c91efaee910f3738f6b777275"),
    ("train", 9999, "1e1a78abb29e32e491cee60fdef17f28"),
    ("test", 0, "8c3fca57a0249af51281756de7e04256"),
    ("test", 7, "f9b1633ae0559c1a0c69ae01864e811d"),
    ("test", 99, "f5c3c78db298040930c0161a13119658"),
]


@pytest.fixture
def fresh_banks(monkeypatch, tmp_path):
    """Banks built anew in this test, with the disk cache in a scratch directory."""
    monkeypatch.setenv("TFENV_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(TerrainBank, "_banks", {})
    return tmp_path


@pytest.mark.parametrize("split, index, fingerprint", FROZEN)
def test_the_frozen_splits_are_unchanged(split, index, fingerprint):
    assert TerrainGenerator().sample(split, index).fingerprint().startswith(fingerprint)


def _assert_row_is_the_terrain(bank: TerrainBank, index: int) -> None:
    terrain = bank.generator.sample(bank.split, index)
    ta = terrain.arrays()
    m = int(bank.n_knots[index])
    assert m == ta.knots_ft.size
    np.testing.assert_array_equal(bank.knots_ft[index, :m], ta.knots_ft)
    np.testing.assert_array_equal(bank.coeffs[index, :m - 1], ta.coeffs)
    assert bank.length_ft[index] == terrain.length_ft
    assert bank.ground_start_ft[index] == terrain.ground(0.0)
    assert bank.ground_end_ft[index] == terrain.ground(terrain.length_ft)
    assert bank.highest_ground_ft[index] == terrain.highest_ground_ft


def test_bank_rows_are_the_generator_terrains_bit_for_bit(fresh_banks):
    train = TerrainBank.of(TerrainGenerator(), "train")
    indices = [0, 1, 42, 777, 5000, 9999]
    train.ensure(indices)
    assert train.filled.sum() == len(indices)
    for index in indices:
        _assert_row_is_the_terrain(train, index)
    test = TerrainBank.of(TerrainGenerator(), "test").fill(progress=False)
    for index in range(test.size):
        _assert_row_is_the_terrain(test, index)


def test_a_full_bank_is_cached_on_disk_and_read_back(fresh_banks):
    bank = TerrainBank.of(TerrainGenerator(), "test").fill(progress=False)
    path = bank.cache_path()
    assert path.is_file() and path.parent == fresh_banks
    TerrainBank._banks.clear()
    again = TerrainBank.of(TerrainGenerator(), "test")
    assert again is not bank and again.filled.all()
    for name in TerrainBank._FIELDS:
        np.testing.assert_array_equal(getattr(again, name), getattr(bank, name))
    # another generator setting is another file
    other = TerrainBank.of(TerrainGenerator(relief_ft=(100.0, 200.0)), "test")
    assert other.cache_path() != path and not other.filled.any()


def test_a_corrupt_cache_file_is_ignored_with_a_warning(fresh_banks):
    bank = TerrainBank(TerrainGenerator(), "test")
    path = bank.cache_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"not a zip file")
    with pytest.warns(UserWarning, match="terrain bank cache"):
        again = TerrainBank.of(TerrainGenerator(), "test")
    assert not again.filled.any()
    again.ensure([3])
    _assert_row_is_the_terrain(again, 3)


def test_the_cache_can_be_switched_off(monkeypatch):
    monkeypatch.setenv("TFENV_CACHE_DIR", "off")
    assert TerrainBank(TerrainGenerator(), "test").cache_path() is None


def _same_as_sync(seed: int, options=None, steps: int = 60, **kwargs) -> None:
    import gymnasium as gym

    n = 5
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       **kwargs)
    sync = gym.make_vec("TerrainFollowRandom-v0", num_envs=n, vectorization_mode="sync", **kwargs)
    a, _ = vec.reset(seed=seed, options=options)
    b, _ = sync.reset(seed=seed, options=options)
    np.testing.assert_array_equal(a, b)
    assert vec.terrains == tuple(e.unwrapped.terrain for e in sync.envs)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        for x, y in zip(vec.step(action)[:4], sync.step(action)[:4]):
            np.testing.assert_array_equal(x, y)
    assert vec.terrains == tuple(e.unwrapped.terrain for e in sync.envs)


def test_bank_resets_equal_single_envs_with_another_clearance_and_split():
    _same_as_sync(3, clearance_ft=350.0, split="test", scenario="paper-2")


def test_bank_resets_with_options_equal_single_envs():
    _same_as_sync(8, options={"initial_mach": 0.8,
                              "initial_x_ft": 1000.0})


def test_an_invalid_default_start_raises_at_reset_as_in_the_single_env():
    import gymnasium as gym

    single = gym.make("TerrainFollowRandom-v0", stall_mach=0.6)
    with pytest.raises(ValueError, match="initial_mach") as want:
        single.reset(seed=0)
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       stall_mach=0.6)
    with pytest.raises(ValueError, match="initial_mach") as got:
        vec.reset(seed=0)
    assert str(got.value) == str(want.value)


@pytest.mark.parametrize("options", [
    {"initial_mach": 1.2, "initial_flight_path_deg": 3.0},
    {"initial_altitude_ft": 2600.0, "initial_mach": 0.9},
])
def test_starts_at_x0_are_set_for_all_rows_at_once_and_equal_single_envs(options, monkeypatch):
    """Reset options of a start at x = 0 take the batched path (no per-row terrain objects),
    with the single environments' numbers bit for bit."""
    from tfenv.vector import TerrainFollowVectorEnv

    per_row = []
    original = TerrainFollowVectorEnv._prepare_initial

    def recorded(self, i, episode, row_options):
        per_row.append(dict(row_options or {}))
        return original(self, i, episode, row_options)

    monkeypatch.setattr(TerrainFollowVectorEnv, "_prepare_initial", recorded)
    _same_as_sync(11, options=options)
    assert not any(per_row), per_row  # only the default start's one-off check ran per row


def test_per_row_start_options_at_x0_equal_single_envs():
    import gymnasium as gym

    n = 4
    mach = np.array([0.6, 0.8, 1.0, 1.4])
    gamma = np.array([-2.0, 0.0, 1.5, 4.0])
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=n, vectorization_mode="vector_entry_point")
    obs, info = vec.reset(seed=21, options={"initial_mach": mach, "initial_flight_path_deg": gamma})
    action = np.tile([0.2, 0.6], (n, 1)).astype(np.float32)
    after = vec.step(action)[0]
    for i in range(n):
        single = gym.make("TerrainFollowRandom-v0")
        first, first_info = single.reset(seed=21 + i, options={"initial_mach": float(mach[i]),
                                                               "initial_flight_path_deg": float(gamma[i])})
        np.testing.assert_array_equal(obs[i], first)
        assert info["altitude_ft"][i] == first_info["altitude_ft"]
        np.testing.assert_array_equal(after[i], single.step(action[i])[0])


def test_a_bad_start_option_of_one_row_raises_the_single_envs_error():
    import gymnasium as gym

    single = gym.make("TerrainFollowRandom-v0")
    with pytest.raises(ValueError, match="initial_mach") as want:
        single.reset(seed=0, options={"initial_mach": 0.1})
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=3, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="initial_mach") as got:
        vec.reset(seed=0, options={"initial_mach": np.array([0.9, 0.1, 0.9])})
    assert str(got.value) == str(want.value)
    with pytest.raises(ValueError, match="initial_altitude_ft must be between the ground"):
        vec.reset(seed=0, options={"initial_altitude_ft": np.array([2500.0, -50.0, 2500.0])})


@pytest.mark.parametrize("clearance_ft", [None, 350.0])
def test_start_references_are_the_terrains_f0_bit_for_bit(clearance_ft):
    import gymnasium as gym

    kwargs = {} if clearance_ft is None else {"clearance_ft": clearance_ft}
    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       **kwargs).unwrapped
    indices = [0, 5, 42, 9000]
    got = vec.start_reference_ft(indices)
    for index, value in zip(indices, got):
        terrain = TerrainGenerator().sample("train", index)
        if clearance_ft is not None:
            terrain = terrain.with_clearance(clearance_ft)
        assert value == float(terrain.reference(0.0))
    with pytest.raises(ValueError, match=r"terrain indices must be in \[0, 10000\)"):
        vec.start_reference_ft([10_000])
    fixed = gym.make_vec("TerrainFollow-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="start_reference_ft is for random terrain"):
        fixed.unwrapped.start_reference_ft([0])


def test_fill_terrain_bank_packs_the_whole_split(fresh_banks):
    import gymnasium as gym

    vec = gym.make_vec("TerrainFollowRandom-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       split="test").unwrapped
    bank = TerrainBank.of(TerrainGenerator(), "test")
    assert not bank.filled.all()
    vec.fill_terrain_bank(progress=False)
    assert bank.filled.all() and bank.cache_path().is_file()
    gym.make_vec("TerrainFollow-v0", num_envs=2,
                 vectorization_mode="vector_entry_point").unwrapped.fill_terrain_bank()  # no-op
