"""The single environment: Gymnasium's checker, seeding, bounds, the task's rewards, errors."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import kernelnav
from kernelnav import KernelNavEnv

PAPER_IDS = list(kernelnav.PAPER_ENV_IDS.values())


def make(env_id, **kw):
    return gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", PAPER_IDS)
def test_env_checker_passes_for_every_paper_world(env_id):
    env = make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped)
    assert env.spec.max_episode_steps == 1000


def test_env_checker_passes_for_a_world_file(room):
    for mode in ("rgb_array", "svg"):
        env = make("kernelnav/World-v0", world=str(room), render_mode=mode,
                   reset_mode="spawn-region", range_noise=0.01)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped)


def test_world_v0_needs_a_world():
    with pytest.raises(TypeError, match="world= is required"):
        make("kernelnav/World-v0")


def rollout(env, seed, steps, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-0.3, 0.3, size=1))
        out.append(np.append(obs, [r, term, trunc]))
        if term or trunc:
            out.append(env.reset()[0])
    return np.concatenate(out)


def test_same_seed_same_episodes_different_seed_different(room):
    kw = dict(reset_mode="spawn-region", range_noise=0.02)
    a = rollout(KernelNavEnv(room, **kw), seed=3, steps=600)
    b = rollout(KernelNavEnv(room, **kw), seed=3, steps=600)
    c = rollout(KernelNavEnv(room, **kw), seed=4, steps=600)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_observations_stay_in_the_box_and_have_its_dtype(room):
    for env in (KernelNavEnv("maze"), KernelNavEnv(room, reset_mode="spawn-region", range_noise=0.5),
                KernelNavEnv("circuit1", profile="gym-gazebo", max_range=3.5)):
        space = env.observation_space
        assert space.dtype == np.float64 and env.action_space.dtype == np.float64
        obs, _ = env.reset(seed=0)
        rng = np.random.default_rng(1)
        seen_max = 0.0
        for _ in range(3000):
            assert obs.dtype == np.float64 and obs.shape == space.shape
            assert space.contains(obs), obs
            seen_max = max(seen_max, obs.max())
            obs, _, term, trunc, _ = env.step(env.action_space.sample() if rng.random() < 0.5 else np.array([0.3]))
            if term or trunc:
                obs, _ = env.reset()
        assert seen_max > 0.0


def test_max_range_sets_the_upper_bound():
    env = KernelNavEnv("maze", max_range=3.5)
    assert np.all(env.observation_space.high == 3.5)
    assert np.all(env.observation_space.low == 0.0)
    np.testing.assert_allclose(env.action_space.high, [0.3])
    np.testing.assert_allclose(KernelNavEnv("maze", max_turn_rate=0.5).action_space.low, [-0.5])


def test_rewards_are_one_per_step_and_minus_200_on_the_crash():
    env = KernelNavEnv("maze")
    env.reset(seed=0)
    rewards = []
    for _ in range(5000):
        _, r, term, trunc, _ = env.step(np.array([0.0]))
        rewards.append(r)
        assert not trunc  # the raw env never truncates
        if term:
            break
    assert term, "driving straight must hit a wall"
    assert rewards[-1] == -200.0 and all(r == 1.0 for r in rewards[:-1])


def test_time_limit_of_the_registered_env_truncates():
    env = make("kernelnav/Round-v0", max_episode_steps=5)
    env.reset(seed=0)
    for i in range(5):
        _, _, term, trunc, _ = env.step(np.array([0.0]))
    assert trunc and not term


def test_render_rgb_array_and_svg():
    env = KernelNavEnv("maze", render_mode="rgb_array", px_per_m=40)
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.min() < 100 and img.max() == 255  # walls and beams drawn on white
    before = img.copy()
    for _ in range(30):
        env.step(np.array([0.3]))
    assert not np.array_equal(before, env.render()), "the robot moved"
    svg = KernelNavEnv("maze", render_mode="svg")
    svg.reset(seed=0)
    assert svg.render().startswith("<svg")


@pytest.mark.parametrize(
    "kwargs, exc, message",
    [
        (dict(world="no/such/world.toml"), FileNotFoundError, "no/such/world.toml"),
        (dict(world="maze", profile="fisheye"), ValueError, "fisheye"),
        (dict(world="maze", crash="bump"), ValueError, "bump"),
        (dict(world="maze", reset_mode="teleport"), ValueError, "teleport"),
        (dict(world="maze", reset_mode="spawn-region"), ValueError, "spawn"),
        (dict(world="maze", dt=-1.0), ValueError, "dt"),
        (dict(world="maze", render_mode="human"), ValueError, "render_mode"),
    ],
)
def test_bad_arguments_raise(kwargs, exc, message):
    with pytest.raises(exc, match=message):
        KernelNavEnv(**kwargs)


def test_bad_world_text_raises_value_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\n")
    with pytest.raises(ValueError, match="bad.toml"):
        KernelNavEnv(bad)


def test_bad_actions_and_order_raise():
    env = KernelNavEnv("maze")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="2 values, expected 1"):
        env.step(np.array([0.0, 0.1]))
    with pytest.raises(ValueError, match="expected numbers"):
        env.step("left")
    # a float32 array, a list and a Python float are all accepted
    for a in (np.array([0.1], dtype=np.float32), [0.1], 0.1):
        env.step(a)
    while not env.step(np.array([0.0]))[2]:
        pass
    with pytest.raises(RuntimeError, match="episode ended"):
        env.step(np.array([0.0]))


def test_world_objects():
    w = kernelnav.World.paper("maze")
    assert w.name and len(w.bounds) == 4
    assert kernelnav.paper_worlds() == ["round", "maze", "circuit2", "circuit1"]
    assert "[spawn]" in kernelnav.paper_world_toml("maze")
    with pytest.raises(ValueError, match="unknown paper world"):
        kernelnav.World.paper("atlantis")
    env = KernelNavEnv(w)
    assert env.world.name == w.name
