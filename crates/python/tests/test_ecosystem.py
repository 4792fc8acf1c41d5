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


def test_inputs_are_treated_alike(policy, tmp_path):
    env = kernelnav.KernelNavEnv("maze")
    env.reset(seed=0)
    for bad in (np.inf, -np.inf, np.nan):
        with pytest.raises(ValueError, match="must be finite"):
            env.step(np.array([bad]))
    with pytest.raises(TypeError, match="None"):
        env.step(None)
    with pytest.raises(ValueError, match="must be finite"):
        kernelnav.Shield().filter([1.0] * 360, float("inf"))
    with pytest.raises(ValueError, match="step_size"):
        SparseExpansion(0.3, dim=1, step_size=1e308)
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ValueError, match="not UTF-8"):
        World.load(latin1)
    far = World.from_toml(
        'name = "far"\n[spawn]\nx = 0.0\ny = 0.0\nyaw = 0.0\n'
        "[[segment]]\nx0 = 25.0\ny0 = -1.0\nx1 = 25.0\ny1 = 1.0\nthickness = 0.1\n",
        "far.toml",
    )
    with pytest.raises(ValueError, match="sees no obstacle"):
        kernelnav.KernelNavEnv(far)
    empty = policy.act(np.zeros((0, 5)))
    assert empty.shape == (0, 1)


def test_each_family_of_error_has_its_class_and_its_builtin(policy, tmp_path):
    from kernelnav import errors

    def check(fn, cls, builtin, match):
        with pytest.raises(cls, match=match) as info:
            fn()
        assert isinstance(info.value, kernelnav.Error) and isinstance(info.value, builtin)

    check(lambda: Policy.from_bytes(b"not a policy file at all, no"), errors.FormatError, ValueError, "<bytes>")
    check(lambda: World.from_toml("name = 3", "w.toml"), errors.WorldError, ValueError, "w.toml")
    check(lambda: kernelnav.train("round", config={"gamma": 2.0}, max_steps=100), errors.ConfigError, ValueError, "gamma")
    check(lambda: kernelnav.train("round", config={"alpha": "x"}, max_steps=100), errors.ConfigError, ValueError, "expected a number")
    check(lambda: kernelnav.train("round", config={"alpha": 1e308}, max_steps=2000), errors.DivergenceError, RuntimeError, "alpha")
    check(lambda: kernelnav.train("round", max_steps=6000, progress=lambda p: False), errors.StoppedError, RuntimeError, "stopped")
    check(lambda: kernelnav.compose([policy], eps=-1.0), errors.ComposeError, ValueError, "eps")
    check(lambda: Policy.load(tmp_path / "none.knaf"), errors.FileMissingError, FileNotFoundError, "none.knaf")
    check(lambda: SparseExpansion(0.3, dim=10**12), errors.SizeError, MemoryError, "dim")
    check(lambda: policy.act(np.zeros(3)), errors.ParameterError, ValueError, "state dimension")


def test_negative_counts_and_seeds_name_their_parameter(policy):
    for call, name in [
        (lambda: policy.evaluate("maze", steps=-1), "steps"),
        (lambda: policy.evaluate("maze", seed=-3), "seed"),
        (lambda: kernelnav.train("round", max_steps=-5), "max_steps"),
        (lambda: kernelnav.train("round", seed=-1), "seed"),
        (lambda: SparseExpansion(0.3, dim=-2), "dim"),
        (lambda: gym.make_vec("kernelnav/Maze-v0", num_envs=-1, vectorization_mode="vector_entry_point"), "num_envs"),
    ]:
        with pytest.raises(ValueError, match=f"{name} must be >= 0"):
            call()


def test_a_ros_map_is_a_world(tmp_path):
    w, h = 12, 9
    pixels = bytearray([254] * (w * h))
    for y in range(h):
        for x in range(w):
            if x in (0, w - 1) or y in (0, h - 1):
                pixels[y * w + x] = 0
    (tmp_path / "lab.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + bytes(pixels))
    (tmp_path / "lab.yaml").write_text(
        "image: lab.pgm\nresolution: 0.25\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    world = World.from_ros_map(tmp_path / "lab.yaml")
    assert world.name == "lab"
    env = kernelnav.KernelNavEnv(world)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (5,) and (obs < 3.0).all()
    assert pickle.loads(pickle.dumps(world)) == world
    bigger = World.from_ros_map(tmp_path / "lab.yaml", scale=2.0, spawn=(1.0, 1.0, 0.0))
    assert bigger.spawn == (1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="unknown cells"):
        World.from_ros_map(tmp_path / "lab.yaml", unknown="maybe")
    (tmp_path / "lab.yaml").write_text("image: lab.pgm\nresolution: -1\n")
    with pytest.raises(kernelnav.WorldError, match="resolution"):
        World.from_ros_map(tmp_path / "lab.yaml")


def test_shields_pickle_and_deepcopy_with_their_settings():
    shield = kernelnav.Shield({"horizon": 150, "corners": True}, sim={"range_noise": 0.01})
    scan = shield.scan(World.paper("maze"), (0.0, 0.0, 0.0))
    for again in (pickle.loads(pickle.dumps(shield)), copy.deepcopy(shield)):
        assert again.settings == shield.settings
        assert np.array_equal(again.angles, shield.angles)
        shield.reset()
        assert again.filter(scan, 0.3) == shield.filter(scan, 0.3)
    plain = pickle.loads(pickle.dumps(kernelnav.Shield()))
    assert plain.settings == kernelnav.Shield().settings
