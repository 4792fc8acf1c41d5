"""Gymnasium environments over sim2d: :class:`KernelNavEnv` (one robot) and
:class:`KernelNavVectorEnv` (many copies stepped in parallel in Rust, GIL released).

The task is the paper's training task: a unicycle robot drives at constant speed; the action is
its turn rate (rad/s, in ``[-max_turn_rate, max_turn_rate]``); the observation is 5 lidar
ranges in ``[0, max_range]``; the reward is +1 per step and -200 on a crash, which terminates
the episode. Observations, actions and rewards are ``float64`` (the simulator's own precision,
so KNAF policies see exactly what they see in Rust).
"""

from __future__ import annotations

import os
from typing import Any, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from kernelnav._native import Sim, VecSim, World, paper_worlds

#: The registered ids of the paper's worlds, by world name.
PAPER_ENV_IDS = {
    "round": "kernelnav/Round-v0",
    "maze": "kernelnav/Maze-v0",
    "circuit2": "kernelnav/Circuit2-v0",
    "circuit1": "kernelnav/Circuit1-v0",
}

#: Episode length of the registered envs (the paper's 1,000-step test).
MAX_EPISODE_STEPS = 1000

WorldArg = Union[str, "os.PathLike[str]", World]


def _world(world: Optional[WorldArg]) -> World:
    if world is None:
        raise TypeError(
            "world= is required: a paper world name "
            f"({', '.join(paper_worlds())}), a world file path or a kernelnav.World"
        )
    if isinstance(world, World):
        return world
    if isinstance(world, str) and world in paper_worlds():
        return World.paper(world)
    return World.load(os.fspath(world))


def _sim_settings(
    profile: Optional[str],
    crash: Optional[str],
    crash_distance: Optional[float],
    range_noise: Optional[float],
    reset_mode: Optional[str],
    max_range: Optional[float],
    speed: Optional[float],
    max_turn_rate: Optional[float],
    dt: Optional[float],
) -> dict:
    """The ``[sim]`` table of a config file; None values take the simulator's defaults."""
    s: dict[str, Any] = {
        "profile": profile,
        "range_noise": range_noise,
        "reset": reset_mode,
        "max_range": max_range,
        "speed": speed,
        "max_turn_rate": max_turn_rate,
        "dt": dt,
    }
    if crash is not None or crash_distance is not None:
        s["crash"] = {"rule": crash or "clearance", "distance": crash_distance}
    return s


def _check_render_mode(render_mode: Optional[str], modes: list[str]) -> None:
    """Refuses a render mode that is not None or one of ``modes``."""
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode {render_mode!r}: expected one of {modes} or None")


def _box(bounds: tuple[list[float], list[float]]) -> spaces.Box:
    """The float64 box from ``(low, high)``."""
    low, high = bounds
    return spaces.Box(
        np.array(low, dtype=np.float64), np.array(high, dtype=np.float64), dtype=np.float64
    )


class KernelNavEnv(gym.Env[np.ndarray, np.ndarray]):
    """One lidar robot in a world, following Gymnasium's API.

    Args:
        world: a paper world name (``"round"``, ``"maze"``, ``"circuit2"``, ``"circuit1"``),
            a world file path, or a :class:`kernelnav.World`.
        profile: sensor profile, ``"paper"`` (default), ``"gym-gazebo"`` or ``"sector-min"``.
        crash: crash rule, ``"clearance"`` (default: the centre within ``crash_distance`` of
            an obstacle) or ``"scan-below"`` (a range below it).
        crash_distance: metres (default 0.2).
        range_noise: standard deviation of Gaussian range noise, metres (default 0).
        reset_mode: ``"spawn"`` (default), ``"spawn-region"`` (a random pose of the world's
            spawn region) or ``"viable"`` (a random pose of its viability kernel).
        max_range, speed, max_turn_rate, dt: the lidar range and the robot (defaults 20 m,
            0.15 m/s, 0.3 rad/s, 0.1 s).
        render_mode: ``None``, ``"rgb_array"`` (an ``H x W x 3`` uint8 image of the world, the
            robot and its beams, rasterised in Rust) or ``"svg"`` (the SVG text).
        px_per_m: render scale.
        shield: ``True`` (default settings) or a dict of :class:`kernelnav.Shield` settings:
            every action passes the scan shield first, which reads its own 360-ray scan (with
            the same ``range_noise``) and may replace the turn rate; ``info`` then holds
            ``shield_replaced`` (bool) and ``shield_action`` (the turn rate applied).

    The registered ids add Gymnasium's ``TimeLimit`` of 1,000 steps; the raw env never
    truncates.
    """

    metadata = {"render_modes": ["rgb_array", "svg"], "render_fps": 10}

    def __init__(
        self,
        world: Optional[WorldArg] = None,
        *,
        profile: Optional[str] = None,
        crash: Optional[str] = None,
        crash_distance: Optional[float] = None,
        range_noise: Optional[float] = None,
        reset_mode: Optional[str] = None,
        max_range: Optional[float] = None,
        speed: Optional[float] = None,
        max_turn_rate: Optional[float] = None,
        dt: Optional[float] = None,
        render_mode: Optional[str] = None,
        px_per_m: float = 60.0,
        shield: Union[None, bool, dict[str, Any]] = None,
    ) -> None:
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.settings = _sim_settings(
            profile, crash, crash_distance, range_noise, reset_mode, max_range, speed,
            max_turn_rate, dt,
        )
        self._sim = Sim(_world(world), self.settings, 0, shield)
        self.observation_space = _box(self._sim.observation_bounds())
        self.action_space = _box(self._sim.action_bounds())
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._sim.dt)}
        self.render_mode = render_mode
        self.px_per_m = px_per_m
        self._sim_seeded = False

    @property
    def world(self) -> World:
        """The world."""
        return self._sim.world

    @property
    def pose(self) -> tuple[float, float, float]:
        """The robot's pose (x, y, yaw)."""
        return self._sim.pose

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode. ``seed`` seeds ``np_random`` and the simulator's reset and noise
        generators; without one, the first reset draws the simulator's seed from
        ``np_random`` and later resets continue its generators. ``options`` is unused."""
        super().reset(seed=seed)
        if seed is not None:
            sim_seed: Optional[int] = seed
        elif not self._sim_seeded:
            sim_seed = int(self.np_random.integers(0, 2**63))
        else:
            sim_seed = None
        self._sim_seeded = True
        return self._sim.reset(sim_seed), {}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Applies the turn rate ``action`` (shape (1,), clipped to the bounds)."""
        return self._sim.step(action)

    def render(self) -> Union[np.ndarray, str, None]:
        """The frame of ``render_mode``."""
        if self.render_mode == "rgb_array":
            return self._sim.render_rgb(self.px_per_m)
        if self.render_mode == "svg":
            return self._sim.render_svg(self.px_per_m)
        gym.logger.warn(
            "render() called without a render_mode; pass render_mode='rgb_array' or 'svg'"
        )
        return None


class KernelNavVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`KernelNavEnv`, stepped in one call in Rust, in parallel
    (rayon) with the GIL released, following ``gymnasium.vector.VectorEnv``.

    ``autoreset_mode`` (a ``gymnasium.vector.AutoresetMode`` or its value) says what happens
    when a copy's episode ends, exactly as Gymnasium's ``SyncVectorEnv`` does it:

    - ``NEXT_STEP`` (the default, Gymnasium's): the step after it resets that copy, returning
      its first observation with reward 0 and ``terminated = truncated = False``, and ignores
      its action;
    - ``SAME_STEP``: the step that ends it resets the copy at once and returns the next
      episode's first observation; the ended episode's last one is in ``info["final_obs"]``
      (``info["_final_obs"]`` masks the copies it holds);
    - ``DISABLED``: nothing resets it; stepping it again before
      ``reset(options={"reset_mask": mask})`` raises ``RuntimeError``.

    Copy ``i`` is seeded with ``seed + i`` on ``reset(seed=seed)``. ``max_episode_steps``
    truncates episodes (``gymnasium.make_vec`` passes the registered 1,000). Other keyword
    arguments as :class:`KernelNavEnv`, except ``shield`` (a shielded vector env is
    ``gymnasium.make_vec(..., vectorization_mode="sync", shield=True)``). ``render()`` returns
    one frame per copy.
    """

    metadata = {
        "render_modes": ["rgb_array", "svg"],
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        world: Optional[WorldArg] = None,
        *,
        max_episode_steps: Optional[int] = None,
        autoreset_mode: Union[AutoresetMode, str] = AutoresetMode.NEXT_STEP,
        profile: Optional[str] = None,
        crash: Optional[str] = None,
        crash_distance: Optional[float] = None,
        range_noise: Optional[float] = None,
        reset_mode: Optional[str] = None,
        max_range: Optional[float] = None,
        speed: Optional[float] = None,
        max_turn_rate: Optional[float] = None,
        dt: Optional[float] = None,
        render_mode: Optional[str] = None,
        px_per_m: float = 60.0,
        shield: Union[None, bool, dict[str, Any]] = None,
    ) -> None:
        if shield is not None and shield is not False:
            raise ValueError(
                "shield: the Rust vector env has no scan shield; use "
                "gymnasium.make_vec(..., vectorization_mode='sync', shield=...) (copies of "
                "KernelNavEnv) instead"
            )
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.settings = _sim_settings(
            profile, crash, crash_distance, range_noise, reset_mode, max_range, speed,
            max_turn_rate, dt,
        )
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode {autoreset_mode!r}: expected one of "
                f"{[m.value for m in AutoresetMode]}"
            ) from None
        native_mode = {
            AutoresetMode.NEXT_STEP: "next-step",
            AutoresetMode.SAME_STEP: "same-step",
            AutoresetMode.DISABLED: "disabled",
        }[self.autoreset_mode]
        self._vec = VecSim(
            _world(world), num_envs, self.settings, 0, max_episode_steps, native_mode
        )
        self.num_envs = num_envs
        self.single_observation_space = _box(self._vec.observation_bounds())
        self.single_action_space = _box(self._vec.action_bounds())
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = render_mode
        self.px_per_m = px_per_m
        self.max_episode_steps = max_episode_steps
        self._sim_seeded = False

    def reset(
        self,
        *,
        seed: Union[int, Sequence[int], None] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Resets every copy, or those where ``options["reset_mask"]`` is true. ``seed``: an
        int (copy ``i`` gets ``seed + i``), one seed per copy, or None (the first reset draws
        seeds from ``np_random``; later ones continue the copies' generators)."""
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
            seeds: Optional[list[int]] = [int(seed) + i for i in range(self.num_envs)]
        elif seed is not None:
            seeds = [int(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
            super().reset(seed=seeds[0])
        else:
            super().reset(seed=None)
            seeds = None
            if not self._sim_seeded:
                seeds = [int(s) for s in self.np_random.integers(0, 2**63, size=self.num_envs)]
        self._sim_seeded = True
        mask = None
        if options is not None and "reset_mask" in options:
            mask = [bool(b) for b in np.asarray(options["reset_mask"], dtype=np.bool_)]
        return self._vec.reset(seeds, mask), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Steps every copy (actions of shape ``(num_envs, 1)``)."""
        obs, rewards, terminated, truncated = self._vec.step(actions)
        infos: dict[str, Any] = {}
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            final, ended = self._vec.final_observations()
            for i in np.flatnonzero(ended):
                infos = self._add_info(infos, {"final_obs": final[i], "final_info": {}}, int(i))
        return obs, rewards, terminated, truncated, infos

    def render(self) -> Optional[tuple[Any, ...]]:
        """One frame per copy, as ``render_mode`` says."""
        if self.render_mode == "rgb_array":
            return tuple(self._vec.render_rgb(i, self.px_per_m) for i in range(self.num_envs))
        if self.render_mode == "svg":
            return tuple(self._vec.render_svg(i, self.px_per_m) for i in range(self.num_envs))
        gym.logger.warn("render() called without a render_mode")
        return None

    def poses(self) -> np.ndarray:
        """The poses of every copy, ``(num_envs, 3)``: x, y, yaw."""
        return self._vec.poses()


def register_envs() -> None:
    """Registers ``kernelnav/<World>-v0`` for the paper's worlds and ``kernelnav/World-v0``
    (needs ``world=``), each with the 1,000-step ``TimeLimit`` and the Rust vector env as its
    ``vector_entry_point`` (called on ``import kernelnav``; idempotent)."""
    entries = [(env_id, {"world": name}) for name, env_id in PAPER_ENV_IDS.items()]
    entries.append(("kernelnav/World-v0", {}))
    for env_id, kwargs in entries:
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="kernelnav.envs:KernelNavEnv",
            vector_entry_point="kernelnav.envs:KernelNavVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=kwargs,
        )
