"""The vector env: the same transitions as Gymnasium's SyncVectorEnv (next-step autoreset),
and Gymnasium's vector utilities accept it."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import kernelnav
from kernelnav import KernelNavEnv, KernelNavVectorEnv


def sync(n, world, limit=None, mode=AutoresetMode.NEXT_STEP, **kw):
    def make():
        env = KernelNavEnv(world, **kw)
        return gym.wrappers.TimeLimit(env, limit) if limit else env
    return SyncVectorEnv([make for _ in range(n)], autoreset_mode=mode)


def step_alike(ours, ref, a):
    """Steps both envs with ``a``; their first four returns must be equal."""
    r1 = ours.step(a)
    r2 = ref.step(a)
    for x, y in zip(r1[:4], r2[:4]):
        np.testing.assert_array_equal(x, y)
    return r1, r2


@pytest.mark.parametrize("limit", [None, 40])
def test_matches_sync_vector_env_step_for_step(room, limit):
    n = 6
    kw = dict(reset_mode="spawn-region", range_noise=0.01)
    ours = KernelNavVectorEnv(n, room, max_episode_steps=limit, **kw)
    ref = sync(n, room, limit, **kw)
    o1, _ = ours.reset(seed=11)
    o2, _ = ref.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(400):
        a = rng.uniform(-0.3, 0.3, size=(n, 1))
        r1, _ = step_alike(ours, ref, a)
        ends += int(np.sum(r1[2] | r1[3]))
    assert ends > 0, "the run must include autoresets"


def test_make_vec_uses_the_rust_vector_env():
    envs = gym.make_vec("kernelnav/Maze-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, KernelNavVectorEnv)
    assert envs.unwrapped.max_episode_steps == 1000
    assert envs.observation_space.shape == (4, 5) and envs.action_space.shape == (4, 1)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = envs.reset(seed=0)
    assert envs.observation_space.contains(obs) and info == {}
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert rew.dtype == np.float64 and term.dtype == np.bool_ and trunc.dtype == np.bool_
    assert envs.observation_space.contains(obs)


def test_gymnasium_vector_wrappers_accept_it():
    envs = KernelNavVectorEnv(8, "round")
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gym.wrappers.vector.NormalizeObservation(envs)
    envs = gym.wrappers.vector.ClipAction(envs)
    envs.reset(seed=1)
    envs.action_space.seed(1)
    finished = 0
    for _ in range(2000):
        _, _, term, trunc, info = envs.step(envs.action_space.sample() * 10)
        if "episode" in info:
            finished += int(info["_episode"].sum())
    assert finished > 0
    one = gym.vector.utils.iterate(envs.action_space, envs.action_space.sample())
    assert len(list(one)) == 8


def test_reset_mask_resets_only_the_masked_envs():
    envs = KernelNavVectorEnv(3, "maze")
    first, _ = envs.reset(seed=0)
    for _ in range(20):
        moved, *_ = envs.step(np.zeros((3, 1)))
    obs, _ = envs.reset(options={"reset_mask": np.array([True, False, False])})
    np.testing.assert_array_equal(obs[0], first[0])
    np.testing.assert_array_equal(obs[1:], moved[1:])


def test_seeds_per_env_and_render():
    envs = KernelNavVectorEnv(2, "maze", render_mode="rgb_array")
    envs.reset(seed=[5, 6])
    frames = envs.render()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].shape[2] == 3
    assert envs.poses().shape == (2, 3)


def test_vector_bad_inputs_raise():
    with pytest.raises(ValueError, match="num_envs"):
        KernelNavVectorEnv(0, "maze")
    envs = KernelNavVectorEnv(4, "maze")
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((4, 1)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="expected 4 envs"):
        envs.step(np.zeros((3, 1)))
    a = np.zeros((4, 1))
    a[2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        envs.step(a)
    with pytest.raises(ValueError, match="3 seeds for 4 envs"):
        envs.reset(seed=[1, 2, 3])


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_other_autoreset_modes_match_sync_vector_env(room, mode):
    n = 6
    kw = dict(reset_mode="spawn-region", range_noise=0.01)
    ours = KernelNavVectorEnv(n, room, max_episode_steps=40, autoreset_mode=mode, **kw)
    ref = sync(n, room, 40, mode, **kw)
    assert ours.metadata["autoreset_mode"] == mode
    np.testing.assert_array_equal(ours.reset(seed=3)[0], ref.reset(seed=3)[0])
    rng = np.random.default_rng(1)
    finals = 0
    for _ in range(300):
        a = rng.uniform(-0.3, 0.3, size=(n, 1))
        r1, r2 = step_alike(ours, ref, a)
        ended = r1[2] | r1[3]
        if mode == AutoresetMode.SAME_STEP:
            assert set(r1[4]) == set(r2[4])
            if ended.any():
                np.testing.assert_array_equal(r1[4]["_final_obs"], r2[4]["_final_obs"])
                for f1, f2 in zip(r1[4]["final_obs"], r2[4]["final_obs"]):
                    if f2 is None:
                        assert f1 is None
                    else:
                        np.testing.assert_array_equal(f1, f2)
                finals += int(ended.sum())
        elif ended.any():
            o1, _ = ours.reset(options={"reset_mask": ended})
            o2, _ = ref.reset(options={"reset_mask": ended})
            np.testing.assert_array_equal(o1, o2)
            finals += int(ended.sum())
    assert finals > 0, "the run must end episodes"


def test_disabled_autoreset_refuses_to_step_an_ended_env(room):
    envs = KernelNavVectorEnv(2, room, max_episode_steps=3, autoreset_mode="Disabled")
    envs.reset(seed=0)
    for _ in range(3):
        *_, trunc, _ = envs.step(np.zeros((2, 1)))
    assert trunc.all()
    with pytest.raises(RuntimeError, match=r"envs \[0, 1\] whose episode ended"):
        envs.step(np.zeros((2, 1)))
    envs.reset(options={"reset_mask": np.array([True, True])})
    envs.step(np.zeros((2, 1)))


def test_an_unknown_autoreset_mode_is_a_value_error(room):
    with pytest.raises(ValueError, match="autoreset_mode 'sometimes'"):
        KernelNavVectorEnv(2, room, autoreset_mode="sometimes")
