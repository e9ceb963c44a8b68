"""The batched vector env flies exactly the trajectories of N single environments."""

from __future__ import annotations

import gymnasium as gym
import numba
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import tfenv  # noqa: F401
from tfenv.vector import TerrainFollowVectorEnv

N = 6
STEPS = 160
MAX_STEPS = 50  # short episodes: some end by truncation, most by a crash


def _actions(seed: int, steps: int = STEPS, n: int = N) -> np.ndarray:
    """Random float32 actions biased to pull up or push over, so that episodes end quickly."""
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    actions[:, ::2, 0] = np.clip(actions[:, ::2, 0] + 1.0, -1, 1)  # climb: envelope or stall
    actions[:, 1::2, 0] = np.clip(actions[:, 1::2, 0] - 0.8, -1, 1)  # dive: ground strike
    return actions


def _assert_same_infos(got: dict, want: dict, where: str) -> None:
    assert got.keys() == want.keys(), f"{where}: keys {got.keys() ^ want.keys()}"
    for key, value in want.items():
        assert got[key].dtype == value.dtype, f"{where}: {key} dtype"
        assert np.array_equal(got[key], value), f"{where}: {key} {got[key]} != {value}"


def _compare(env_id: str, seed: int, **kwargs) -> tuple[int, int]:
    vec = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(env_id, num_envs=N, vectorization_mode="sync", **kwargs)
    assert isinstance(vec.unwrapped, TerrainFollowVectorEnv)
    assert isinstance(sync, SyncVectorEnv)
    assert vec.observation_space == sync.observation_space
    assert vec.action_space == sync.action_space
    assert vec.single_observation_space == sync.single_observation_space
    obs, info = vec.reset(seed=seed)
    obs_ref, info_ref = sync.reset(seed=seed)
    assert obs.dtype == np.float32
    assert np.array_equal(obs, obs_ref)
    _assert_same_infos(info, info_ref, "reset")
    ends = truncations = 0
    for t, action in enumerate(_actions(seed)):
        got = vec.step(action)
        want = sync.step(action)
        for name, a, b in zip(("obs", "reward", "terminated", "truncated"), got[:4], want[:4]):
            assert a.dtype == b.dtype, f"step {t}: {name} dtype"
            assert np.array_equal(a, b), f"step {t}: {name}\n{a}\n{b}"
        _assert_same_infos(got[4], want[4], f"step {t}")
        ends += int(np.sum(got[2] | got[3]))
        truncations += int(np.sum(got[3]))
    vec.close()
    sync.close()
    return ends, truncations


def test_make_vec_returns_the_batched_env():
    env = gym.make_vec("TerrainFollow-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(env, TerrainFollowVectorEnv)
    assert env.num_envs == 3
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.max_episode_steps == "auto"
    assert env.decision_interval_s == 0.1
    assert env.observation_space.shape == (3, *env.single_observation_space.shape)
    env.close()


def test_same_trajectories_as_sync_vector_env_across_resets():
    ends, truncations = _compare("TerrainFollow-v0", seed=11, max_episode_steps=MAX_STEPS)
    assert ends >= 2 * N  # every sub-environment went through at least two autoresets
    assert truncations > 0


def test_same_trajectories_with_a_terrain_per_sub_env():
    ends, _ = _compare("TerrainFollowRandom-v0", seed=5, max_episode_steps=MAX_STEPS)
    assert ends >= 2 * N


def test_random_terrains_differ_between_sub_envs_and_follow_the_seed():
    env = gym.make_vec("TerrainFollowRandom-v0", num_envs=4,
                       vectorization_mode="vector_entry_point")
    env.reset(seed=3)
    names = [t.name for t in env.terrains]
    assert len(set(names)) == 4
    single = gym.make("TerrainFollowRandom-v0")
    single.reset(seed=3 + 2)
    assert single.unwrapped.terrain == env.terrains[2]
    env.reset(seed=3)
    assert [t.name for t in env.terrains] == names


@pytest.mark.parametrize("threads", sorted({1, numba.config.NUMBA_NUM_THREADS}))
def test_parallel_kernel_gives_the_same_numbers_on_any_number_of_threads(threads):
    kwargs = dict(num_envs=N, vectorization_mode="vector_entry_point", max_episode_steps=MAX_STEPS)
    serial = gym.make_vec("TerrainFollowRandom-v0", parallel=False, **kwargs)
    threaded = gym.make_vec("TerrainFollowRandom-v0", parallel=True, **kwargs)
    assert (serial.unwrapped.parallel, threaded.unwrapped.parallel) == (False, True)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        a, info_a = serial.reset(seed=2)
        b, info_b = threaded.reset(seed=2)
        assert np.array_equal(a, b) and _same_infos(info_a, info_b)
        for action in _actions(2, steps=60):
            out_a, out_b = serial.step(action), threaded.step(action)
            for x, y in zip(out_a[:4], out_b[:4]):
                assert np.array_equal(x, y)
            assert _same_infos(out_a[4], out_b[4])
    finally:
        numba.set_num_threads(before)


def _same_infos(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_parallel_auto_threads_large_batches_and_a_busy_launch_falls_back_to_the_loop():
    from tfenv._jit import tbb_threads
    from tfenv.batch import _PARALLEL_LAUNCH, PARALLEL_MIN_ENVS

    many = numba.config.NUMBA_NUM_THREADS > 1 and tbb_threads()  # threads on TBB only
    make = lambda n, **kw: gym.make_vec("TerrainFollow-v0", num_envs=n,  # noqa: E731
                                        vectorization_mode="vector_entry_point", **kw).unwrapped
    assert make(PARALLEL_MIN_ENVS).parallel is many
    assert make(PARALLEL_MIN_ENVS - 1).parallel is False
    with pytest.raises(ValueError, match="parallel must be True, False or 'auto'"):
        make(2, parallel="yes")
    threaded, serial = make(4, parallel=True), make(4, parallel=False)
    threaded.reset(seed=0)
    serial.reset(seed=0)
    with _PARALLEL_LAUNCH:  # another thread's launch under way: the loop, the same numbers
        got = threaded.step(np.full((4, 2), 0.3, np.float32))
    assert np.array_equal(got[0], serial.step(np.full((4, 2), 0.3, np.float32))[0])


def test_reset_mask_and_options():
    env = gym.make_vec("TerrainFollow-v0", num_envs=3, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros((3, 2), np.float32))
    mask = np.array([False, True, False])
    obs, info = env.reset(options={"reset_mask": mask, "initial_altitude_ft": 900.0})
    assert info["altitude_ft"][1] == 900.0 and info["time_s"][1] == 0.0
    assert info["_altitude_ft"].tolist() == mask.tolist()
    assert info["time_s"][0] == 0.0  # masked out: no info
    assert env.unwrapped._s[0, 0] == pytest.approx(0.5)  # row 0 neither reset nor stepped
    single = gym.make("TerrainFollow-v0")
    first, _ = single.reset(options={"initial_altitude_ft": 900.0})
    assert np.array_equal(obs[1], first)
    with pytest.raises(ValueError, match="initial_altitude_ft"):
        env.reset(options={"initial_altitude_ft": -1e6})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"altitude": 1.0})
    with pytest.raises(TypeError, match="reset_mask"):
        env.reset(options={"reset_mask": [True, False, True]})


def test_step_returns_its_own_arrays_and_names_every_event():
    """The kernel keeps the step counts and flags in place: what step returns is a copy that the
    caller may change, and ``event`` names each terminated row's event (None elsewhere)."""
    from tfenv.dynamics import EVENT_NAMES, EVENT_NONE
    from tfenv.vector import _EVENT_NAME_OF, RESET

    assert [_EVENT_NAME_OF[code] for code in range(EVENT_NONE + 1, len(EVENT_NAMES))] == \
        list(EVENT_NAMES[EVENT_NONE + 1:])
    assert _EVENT_NAME_OF[EVENT_NONE] is None and _EVENT_NAME_OF[RESET] is None
    assert _EVENT_NAME_OF[-1] is None  # INVALID_ACTION
    env = TerrainFollowVectorEnv(num_envs=N, max_episode_steps=MAX_STEPS)
    env.reset(seed=3)
    seen = set()
    for t, action in enumerate(_actions(3)):
        _, _, terminated, truncated, info = env.step(action)
        ended = terminated | truncated
        if terminated.any():
            codes = env._events[terminated]
            assert info["event"][terminated].tolist() == [EVENT_NAMES[c] for c in codes]
            assert all(name is None for name in info["event"][~terminated])
            seen.update(info["event"][terminated].tolist())
        terminated[:] = False  # the caller's copies: the next step still resets these rows
        truncated[:] = False
        _, reward, terminated2, truncated2, info2 = env.step(action)
        assert np.all(reward[ended] == 0.0) and not (terminated2[ended] | truncated2[ended]).any()
        assert np.all(info2["time_s"][ended] == 0.0), f"step {t}: the ended rows were reset"
    assert "ground_strike" in seen  # the dives of _actions end on the ground


def test_bad_actions_and_modes():
    env = gym.make_vec("TerrainFollow-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros((2, 2)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="render"):
        TerrainFollowVectorEnv(num_envs=2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="autoreset_mode"):
        TerrainFollowVectorEnv(num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP)
    with pytest.raises(ValueError, match="phi"):
        TerrainFollowVectorEnv(num_envs=2, phi=2.0)

    disabled = TerrainFollowVectorEnv(num_envs=2, max_episode_steps=3,
                                      autoreset_mode=AutoresetMode.DISABLED)
    disabled.reset(seed=0)
    for _ in range(3):
        _, _, _, truncated, _ = disabled.step(np.zeros((2, 2)))
    assert truncated.all()
    with pytest.raises(RuntimeError, match="DISABLED"):
        disabled.step(np.zeros((2, 2)))
    disabled.reset(options={"reset_mask": np.array([True, True])})
    disabled.step(np.zeros((2, 2)))


def test_sb3_adapter_matches_dummy_vec_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.training.vec_env import make_sb3_vec_env

    env_id = "TerrainFollowRandom-v0"
    ours = make_sb3_vec_env(env_id, n_envs=N, seed=7, monitor=False, max_episode_steps=MAX_STEPS)
    ref = DummyVecEnv([lambda: gym.make(env_id, max_episode_steps=MAX_STEPS)] * N)
    ref.seed(7)
    assert np.array_equal(ours.reset(), ref.reset())
    dones_seen = 0
    for t, action in enumerate(_actions(7, steps=120)):
        obs, rew, done, infos = ours.step(action)
        obs_r, rew_r, done_r, infos_r = ref.step(action)
        assert np.array_equal(obs, obs_r), t
        assert rew.dtype == rew_r.dtype and np.array_equal(rew, rew_r), t
        assert np.array_equal(done, done_r), t
        for got, want in zip(infos, infos_r):
            assert got.keys() == want.keys(), t
            for key, value in want.items():
                assert np.array_equal(got[key], value), (t, key)
        dones_seen += int(done.sum())
    assert dones_seen >= N


def test_sb3_vec_env_trains_with_ppo():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from baselines.training.vec_env import make_sb3_vec_env

    env = make_sb3_vec_env("TerrainFollow-v0", n_envs=4, seed=0)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    assert model.num_timesteps >= 128


# ---------------------------------------------------------------------- the kernels' fast paths
def test_terrain_search_from_a_hint_gives_terrain_eval_bit_for_bit():
    from tfenv.generator import TerrainGenerator
    from tfenv.scenarios import paper_terrain
    from tfenv.terrain import terrain_eval, terrain_eval_from, terrain_piece

    for terrain in (paper_terrain(), TerrainGenerator().sample("train", 3)):
        ta = terrain.arrays()
        knots = ta.knots_ft
        n = knots.size
        xs = np.concatenate([knots, np.nextafter(knots, -np.inf), np.nextafter(knots, np.inf),
                             np.linspace(knots[0] - 2000.0, knots[-1] + 2000.0, 157)])
        for x in xs:
            want = terrain_eval(ta, x)
            piece = terrain_piece(ta, x)
            assert 0 <= piece <= n - 2
            for hint in range(n - 1):
                g, g1, g2, got_piece = terrain_eval_from(ta, x, hint)
                assert (g, g1, g2) == want, (x, hint)
                assert got_piece == piece, (x, hint)


def test_internal_kernels_agree_with_the_public_ones_bit_for_bit():
    from tfenv import stepper
    from tfenv.dynamics import _derivatives, advance, advance_with_ground, derivatives
    from tfenv.observation import observe, observe_at
    from tfenv.terrain import terrain_eval_from, terrain_piece

    env = gym.make("TerrainFollow-v0").unwrapped
    env.reset(seed=0)
    setup = env.episode_setup()
    ac, ta, cp, ep = setup.ac, setup.ta, setup.cp, setup.ep
    rng = np.random.default_rng(0)
    for _ in range(50):
        y, v, gamma = rng.uniform(100, 3000), rng.uniform(300, 1500), rng.uniform(-0.5, 0.5)
        alpha, eta = rng.uniform(-0.17, 0.35), rng.uniform(0, 1)
        assert derivatives(ac, y, v, gamma, alpha, eta) == _derivatives(
            ac, y, v, gamma, alpha, np.cos(alpha), np.sin(alpha), eta)
        s = np.array([0.0, rng.uniform(0, 60_000), y, v, gamma, 0.0])
        s1, s2 = s.copy(), s.copy()
        args = (alpha, eta, ep[stepper.E_DT], 3, ep[stepper.E_XF], ep[stepper.E_STALL_MACH],
                ep[stepper.E_GAMMA_MAX], ep[stepper.E_CEILING], ep[stepper.E_MAX_DEVIATION])
        event = advance(ac, ta, cp[0], cp[1], s1, *args)
        event2, ground, slope, curvature, piece = advance_with_ground(ac, ta, cp[0], cp[1], s2,
                                                                      *args)
        assert event == event2 and np.array_equal(s1, s2)
        assert (ground, slope, curvature, piece) == terrain_eval_from(
            ta, s2[1], terrain_piece(ta, s2[1]))
        prev = rng.uniform(-1, 1, 2)
        o1 = np.zeros(env.observation_space.shape, np.float32)
        o2 = o1.copy()
        observe(ac, ta, s2, prev, ep[stepper.E_XF], ep[stepper.E_VF], ep[stepper.E_YF],
                ep[stepper.E_PREVIEW_SPACING], setup.low, setup.high, o1)
        observe_at(ac, ta, s2, prev, ep[stepper.E_XF], ep[stepper.E_VF], ep[stepper.E_YF],
                   ep[stepper.E_PREVIEW_SPACING], setup.low, setup.high, ground, slope,
                   curvature, piece, o2)
        assert np.array_equal(o1, o2)


def test_reset_options_per_sub_environment_match_single_envs():
    n = 3
    env = gym.make_vec("TerrainFollow-v0", num_envs=n, vectorization_mode="vector_entry_point")
    altitude = np.array([400.0, 650.0, 900.0])
    mach = np.array([0.6, 0.9, 1.2])
    x0 = np.array([0.0, 12_000.0, 40_000.0])
    options = {"initial_altitude_ft": altitude, "initial_mach": mach, "initial_x_ft": x0,
               "initial_flight_path_deg": 2.0}
    obs, info = env.reset(seed=5, options=options)
    actions = np.tile([0.1, 0.5], (n, 1))
    after = env.step(actions)[0]
    for i in range(n):
        single = gym.make("TerrainFollow-v0")
        first, _ = single.reset(seed=5 + i, options={"initial_altitude_ft": float(altitude[i]),
                                                     "initial_mach": float(mach[i]),
                                                     "initial_x_ft": float(x0[i]),
                                                     "initial_flight_path_deg": 2.0})
        np.testing.assert_array_equal(obs[i], first)
        np.testing.assert_array_equal(after[i], single.step(actions[i])[0])
    np.testing.assert_array_equal(info["x_ft"], x0)
    np.testing.assert_allclose(info["altitude_ft"], altitude)
    with pytest.raises(ValueError, match=r"initial_mach.*shape \(3,\)"):
        env.reset(options={"initial_mach": np.ones(2)})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"initial_speed": 1.0})
