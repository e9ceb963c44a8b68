"""Training aids: start states (at x = 0 and along the reference), progress shaping, residual
action, and their evaluation policies."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import tfenv  # noqa: F401
from baselines.policies.residual import ResidualPolicy, classical_for
from baselines.rollout.episode import rollout
from baselines.training.aids import ProgressShaping, RandomStarts, ResidualClassical, next_terrain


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


def test_starts_along_the_reference_lie_on_f_and_fly_along_it():
    env = RandomStarts(gym.make("TerrainFollow-v0"), height_above_reference_ft=(0.0, 0.0),
                       along_reference=0.75, along_max_fraction=0.5)
    base = env.unwrapped
    x0s = []
    for seed in range(40):
        _, info = env.reset(seed=seed)
        x0 = info["x_ft"]
        x0s.append(x0)
        assert info["altitude_ft"] == pytest.approx(base.reference_altitude_ft(x0), abs=1e-9)
        slope = float(base.terrain.reference(x0, 1))
        assert np.tan(np.radians(info["flight_path_deg"])) == pytest.approx(slope, abs=1e-12)
        assert info["time_s"] == 0.0 and info["cost"] == 0.0
    x0s = np.array(x0s)
    assert 0.0 <= x0s.min() and x0s.max() <= 0.5 * base.terrain.length_ft
    along = np.mean(x0s > 0)
    assert 0.5 < along < 0.95  # about 3/4 start along the reference, the rest at x = 0
    with pytest.raises(ValueError, match="along_reference must be a probability"):
        RandomStarts(gym.make("TerrainFollow-v0"), along_reference=1.5)


@pytest.mark.parametrize("along", [0.0, 0.6])
def test_random_starts_on_random_terrain_are_drawn_on_the_terrain_flown(along):
    env = RandomStarts(gym.make("TerrainFollowRandom-v0"), height_above_reference_ft=(50.0, 250.0),
                       along_reference=along)
    base = env.unwrapped
    names, heights = set(), []
    for seed in [3, None, None, 11, None, None, None, None]:
        predicted = next_terrain(base, seed)
        _, info = env.reset(seed=seed)
        assert base.terrain == predicted  # the start was drawn for the terrain flown
        names.add(base.terrain.name)
        height = info["altitude_ft"] - float(base.terrain.reference(info["x_ft"]))
        heights.append(height)
        if info["x_ft"] > 0:
            slope = float(base.terrain.reference(info["x_ft"], 1))
            assert np.tan(np.radians(info["flight_path_deg"])) == pytest.approx(slope, abs=1e-12)
    assert len(names) >= 6 and all(n.startswith("train-") for n in names)
    assert 50.0 <= min(heights) and max(heights) <= 250.0 and np.ptp(heights) > 50.0


def test_batched_random_starts_follow_each_rows_terrain():
    from baselines.training.aids import BatchRandomStarts
    from baselines.training.vec_env import make_sb3_vec_env

    starts = BatchRandomStarts(height_above_reference_ft=(50.0, 250.0), along_reference=0.5, seed=1)
    venv = make_sb3_vec_env("TerrainFollowRandom-v0", n_envs=16, seed=5, monitor=False,
                            start_options=starts)
    venv.reset()
    batched = venv.venv
    checked, along = 0, 0
    for _ in range(300):  # nose down: crashes, and the immediate resets on new terrains
        infos = venv.reset_infos
        for i, info in enumerate(infos):
            terrain = batched.terrains[i]
            height = info["altitude_ft"] - float(terrain.reference(info["x_ft"]))
            assert 50.0 - 1e-6 <= height <= 250.0 + 1e-6, (i, terrain.name, height)
            along += info["x_ft"] > 0
            checked += 1
        _, _, dones, _ = venv.step(np.tile([-1.0, 1.0], (16, 1)))
    assert checked > 16 and 0 < along < checked


def _classical_episode(venv):
    """Rewards of one episode of the classical controller in a one-env VecEnv."""
    controller = classical_for(gym.make("TerrainFollow-v0"))
    obs = venv.reset()
    rewards = []
    while True:
        obs, reward, done, info = venv.step(controller.act(obs[0])[None])
        rewards.append(float(reward[0]))
        if done[0]:
            return np.array(rewards), info[0]


@pytest.mark.parametrize("gamma", [1.0, 0.99])
def test_progress_shaping_is_potential_based(gamma):
    plain, _ = _classical_episode(DummyVecEnv([lambda: gym.make("TerrainFollow-v0")]))
    shaped, info = _classical_episode(
        ProgressShaping(DummyVecEnv([lambda: gym.make("TerrainFollow-v0")]), gamma=gamma))
    assert info["event"] == "arrived" and len(shaped) == len(plain)
    bonus = shaped - plain  # gamma * Phi(s') - Phi(s); arrival takes Phi(s) back
    assert bonus[-1] < -25.0
    # the discounted shaped return is the plain one minus Phi(s0) = 0 (x0 = 0): Ng et al.
    discount = gamma ** np.arange(len(plain))
    # (rewards are float32 in a VecEnv)
    assert np.dot(discount, shaped) == pytest.approx(np.dot(discount, plain), rel=1e-6)
    if gamma == 1.0:  # at gamma 1 every step pays its progress, phi x_{T-1} / a0 in all
        assert np.all(bonus[:-1] > 0)
        assert bonus[:-1].sum() == pytest.approx(-bonus[-1], rel=1e-6)
        assert bonus[:-1].sum() == pytest.approx(0.5 * 66_520.0 / 1114.9, rel=2e-3)  # one step short
    with pytest.raises(ValueError, match="gamma must be in"):
        ProgressShaping(DummyVecEnv([lambda: gym.make("TerrainFollow-v0")]), gamma=0.0)


# ---------------------------------------------------------------- the registry
def test_an_unknown_aid_is_refused_with_the_list():
    from baselines.common.errors import UserError
    from baselines.training.aids import AIDS, get_aid

    with pytest.raises(UserError, match="unknown aid 'residuals'; choose one of none, residual"):
        get_aid("residuals")
    assert all(get_aid(name) is aid for name, aid in AIDS.items())


def test_a_new_aid_is_one_registry_entry(monkeypatch):
    """An aid added to AIDS alone reaches the hyperparameters, the pipeline's training envs and
    the policy flown at evaluation: every consumer asks the aid object."""
    from baselines.pipeline.run import vec_env_for
    from baselines.training import aids
    from baselines.training.hyperparams import load_hyperparams
    from baselines.training.loading import flown_policy

    flown = []
    mine = aids.Aid("mine", "a test aid", env_wrapper=({"tests.fake.Wrapper": {"k": 2}},),
                    batched=False, flown=lambda policy, kwargs, env: flown.append(kwargs) or "flown")
    monkeypatch.setitem(aids.AIDS, "mine", mine)
    params = load_hyperparams("ppo", "TerrainFollowRandom-v0", "mine")
    assert params["env_wrapper"][-1] == {"tests.fake.Wrapper": {"k": 2}}
    assert load_hyperparams("ppo", "TerrainFollowRandom-v0")["env_wrapper"] == params["env_wrapper"][:-1]
    assert vec_env_for("mine") == "dummy" and vec_env_for("none") == "native"
    assert aids.wrapper_aid("tests.fake.Wrapper") is mine
    assert flown_policy("policy", params) == "flown" and flown == [{"k": 2}]


def test_runs_of_the_flat_package_name_their_wrappers_by_the_current_classes():
    """settings.json of a run trained before the sub-packages names baselines.aids.*"""
    from baselines.training.aids import AIDS, wrapper_aid
    from baselines.training.wrappers import wrapper_chain, wrapper_entries

    entries = ["baselines.aids.RandomStarts", {"baselines.aids.ResidualClassical": {"scale": 0.2}}]
    names = [name for name, _ in wrapper_entries(entries)]
    assert names == ["baselines.training.aids.RandomStarts", "baselines.training.aids.ResidualClassical"]
    assert wrapper_aid(names[1]) is AIDS["residual"]
    env = wrapper_chain(entries)(gym.make("TerrainFollow-v0"))
    assert isinstance(env, ResidualClassical) and env.scale == 0.2
    assert isinstance(env.env, RandomStarts)


def test_fine_tuning_needs_a_clone():
    from baselines.training.aids import Aid

    with pytest.raises(ValueError, match="fine-tuning needs a clone"):
        Aid("ft", "fine-tuning of nothing", finetunes=True)


def test_peeking_the_next_draw_leaves_the_rng_as_it_was():
    from baselines.training.aids import _peek_integers

    rng = np.random.default_rng(7)
    rng.integers(10)  # mid-stream
    twin = np.random.default_rng(7)
    twin.integers(10)
    peeked = [_peek_integers(rng, 9990) for _ in range(3)]
    assert peeked == [peeked[0]] * 3  # the same draw each time: the state was put back
    assert rng.bit_generator.state == twin.bit_generator.state
    assert int(rng.integers(9990)) == peeked[0] == int(twin.integers(9990))


@pytest.mark.parametrize("seeded", [True, False])
def test_batched_starts_at_x0_use_the_bank_and_equal_the_terrain_path(seeded):
    """The fast path of BatchRandomStarts (F(0) from the bank) gives the starts of the path over
    terrain objects, bit for bit, and leaves every row's RNG as it was."""
    from baselines.training.aids import BatchRandomStarts, draw_starts, next_terrains

    venv = gym.make_vec("TerrainFollowRandom-v0", num_envs=6,
                        vectorization_mode="vector_entry_point").unwrapped
    venv.reset(seed=3)
    mask = np.array([True, False, True, True, False, True])
    seeds = [100 + i for i in range(6)] if seeded else None
    states = [rng.bit_generator.state for rng in venv.np_random]
    fast = BatchRandomStarts(height_above_reference_ft=(50.0, 250.0), seed=4)(venv, mask, seeds)
    assert [rng.bit_generator.state for rng in venv.np_random] == states
    rows = np.flatnonzero(mask)
    terrains = [None] * 6
    for i, terrain in zip(rows, next_terrains(venv, rows, seeds)):
        terrains[i] = terrain
    terrains = [t if t is not None else terrains[rows[0]] for t in terrains]
    slow = draw_starts(np.random.default_rng(4), terrains, (50.0, 250.0), (0.5, 1.45), 6)
    assert fast.keys() == slow.keys()
    for key in slow:
        np.testing.assert_array_equal(fast[key][mask], slow[key][mask])
    obs, info = venv.reset(seed=seeds, options={**fast, "reset_mask": mask})
    flown = np.array([float(t.reference(0.0)) for t in venv.terrains])
    height = info["altitude_ft"][mask] - flown[mask]
    assert np.all((50.0 <= height) & (height <= 250.0))
