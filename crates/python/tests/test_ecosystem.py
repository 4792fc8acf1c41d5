"""What a Python user hits first: pickling and deepcopy, world names and World objects where a
world is taken, sizes checked before allocating, Ctrl-C in long calls, non-finite input."""

import _thread
import copy
import os
import pickle
import threading

import gymnasium as gym
import numpy as np
import pytest

import kernelnav
from kernelnav import Policy, SparseExpansion, World


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return kernelnav.train("round", max_steps=3000, out=tmp_path_factory.mktemp("run"))


def test_policies_pickle_and_deepcopy_to_equal_policies(policy, tmp_path):
    for again in (pickle.loads(pickle.dumps(policy)), copy.deepcopy(policy), copy.copy(policy)):
        assert again == policy and hash(again) == hash(policy)
        assert again.to_bytes() == policy.to_bytes()
        obs = np.random.default_rng(1).uniform(0.2, 3.0, size=(20, 5))
        assert np.array_equal(again.act(obs), policy.act(obs))
    policy.save(tmp_path / "p.knaf")
    assert (tmp_path / "p.knaf").read_bytes() == policy.to_bytes()
    other = kernelnav.train("round", max_steps=3000, seed=5)
    assert other != policy
    assert policy != "not a policy"
    with pytest.raises(ValueError, match="<bytes>"):
        Policy.from_bytes(policy.to_bytes()[:40])


def test_worlds_pickle_and_deepcopy(room):
    for w in (World.paper("maze"), World.load(room), World.from_toml(World.paper("round").toml, "r")):
        for again in (pickle.loads(pickle.dumps(w)), copy.deepcopy(w)):
            assert again == w and hash(again) == hash(w)
            assert again.name == w.name and again.origin == w.origin
            assert again.to_svg() == w.to_svg()


def test_sparse_expansions_pickle_and_deepcopy():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(300, 2))
    f = SparseExpansion(0.4, dim=2, step_size=0.5, eps=1e-4)
    f.fit(x, np.sin(3 * x[:, 0]) * x[:, 1])
    test = rng.uniform(-1, 1, size=(50, 2))
    for g in (pickle.loads(pickle.dumps(f)), copy.deepcopy(f)):
        assert g.model_order == f.model_order
        assert g.to_bytes() == f.to_bytes()
        assert np.array_equal(g.predict(test), f.predict(test))


def test_worlds_are_taken_by_name_object_or_path(policy, repo, tmp_path):
    old = os.getcwd()
    os.chdir(tmp_path)  # no checkout here: "maze" is the embedded world
    try:
        by_name = policy.evaluate("maze", steps=300)
        by_object = policy.evaluate(World.paper("maze"), steps=300)
        trained = kernelnav.train(World.paper("round"), max_steps=1000)
    finally:
        os.chdir(old)
    by_path = policy.evaluate(repo / "worlds" / "maze.toml", steps=300)
    assert by_name == by_object == by_path
    assert trained.model_order > 0
    with pytest.raises(FileNotFoundError):
        policy.evaluate(tmp_path / "no-such-world.toml")
    with pytest.raises(TypeError, match="World"):
        policy.evaluate(42)


def test_sizes_beyond_any_machine_are_refused_before_allocating():
    with pytest.raises(MemoryError, match="dim"):
        SparseExpansion(0.3, dim=10**12)
    with pytest.raises(MemoryError, match="outputs"):
        SparseExpansion(0.3, dim=2, outputs=10**12)
    with pytest.raises(MemoryError, match="num_envs"):
        gym.make_vec("kernelnav/Maze-v0", num_envs=10**9, vectorization_mode="vector_entry_point")


def test_predict_refuses_non_finite_input():
    f = SparseExpansion(0.4, dim=2)
    f.fit(np.zeros((3, 2)), np.ones(3))
    with pytest.raises(ValueError, match="not finite"):
        f.predict(np.array([[np.nan, 0.0]]))


def interrupt_after(seconds):
    t = threading.Timer(seconds, _thread.interrupt_main)
    t.start()
    return t


def test_ctrl_c_stops_a_long_evaluation_and_fit(policy):
    t = interrupt_after(0.5)
    with pytest.raises(KeyboardInterrupt):
        policy.evaluate("maze", steps=10**9)
    t.join()
    f = SparseExpansion(0.05, dim=2, eps=1e-9)
    x = np.random.default_rng(0).uniform(-1, 1, size=(2_000_000, 2))
    t = interrupt_after(0.5)
    with pytest.raises(KeyboardInterrupt):
        f.fit(x, x[:, 0])
    t.join()
    assert f.model_order > 0  # what was fitted before the interrupt stays
