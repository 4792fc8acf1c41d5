"""Type stubs of the native core ``kernelnav._native`` (the Rust extension)."""

import os
from typing import Any, Callable, Optional, Sequence, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "Policy",
    "Shield",
    "Sim",
    "SparseExpansion",
    "VecSim",
    "World",
    "__version__",
    "compose",
    "paper_world_toml",
    "paper_worlds",
    "train",
]

_Path = Union[str, os.PathLike[str]]
# A world file's path, the name of one of the paper's worlds ("maze"), or a World.
_WorldArg = Union[str, os.PathLike[str], "World"]
_Floats = Union[float, Sequence[float], npt.NDArray[np.floating[Any]]]

__version__: str

def paper_worlds() -> list[str]:
    """The names of the paper's four worlds: round, maze, circuit2, circuit1."""

def paper_world_toml(name: str) -> str:
    """The TOML text of one of the paper's worlds (embedded in the package)."""

@final
class World:
    """A validated world: walls, cylinders, polygons and a spawn pose."""

    @staticmethod
    def load(path: _Path) -> World:
        """Reads and validates a world file. FileNotFoundError / ValueError naming the file."""
    @staticmethod
    def from_toml(text: str, origin: str = "<string>") -> World:
        """Parses world TOML text; ``origin`` names it in error messages."""
    @staticmethod
    def from_ros_map(
        yaml: _Path,
        scale: Optional[float] = None,
        spawn: Optional[tuple[float, float, float]] = None,
        unknown: str = "obstacle",
    ) -> World:
        """A ROS map_server occupancy map (YAML + PGM or PNG) as a world, occupied cells merged
        into rectangles; ``unknown`` cells are "obstacle" (default) or "free"."""
    @staticmethod
    def paper(name: str) -> World:
        """One of the paper's worlds ("round", "maze", "circuit2", "circuit1")."""
    @property
    def name(self) -> str: ...
    @property
    def origin(self) -> str: ...
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the obstacles, metres."""
    @property
    def spawn(self) -> tuple[float, float, float]:
        """The spawn pose (x, y, yaw)."""
    def clearance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest obstacle surface, metres."""
    def to_svg(self) -> str:
        """An SVG drawing of the world."""
    @property
    def toml(self) -> str:
        """The TOML text the world was read from."""
    def __reduce__(self) -> tuple[Any, tuple[str, str]]: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...

@final
class Sim:
    """One environment (the core of kernelnav.KernelNavEnv)."""

    def __new__(
        cls,
        world: World,
        settings: Optional[dict[str, Any]] = None,
        seed: int = 0,
        shield: Union[None, bool, dict[str, Any]] = None,
    ) -> Sim:
        """``settings``: the keys of a config file's ``[sim]`` table (None values: defaults).
        ``shield``: True or a dict of Shield settings to pass every command through a scan
        shield (``info`` then holds ``shield_replaced`` and ``shield_action``)."""
    @property
    def shielded(self) -> bool: ...
    def observation_bounds(self) -> tuple[list[float], list[float]]: ...
    def action_bounds(self) -> tuple[list[float], list[float]]: ...
    @property
    def dt(self) -> float: ...
    def reset(self, seed: Optional[int] = None) -> npt.NDArray[np.float64]:
        """Starts an episode; ``seed`` reseeds the reset and noise generators."""
    def step(self, action: _Floats) -> tuple[npt.NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """One step: (observation, reward, terminated, truncated, info)."""
    @property
    def pose(self) -> tuple[float, float, float]: ...
    @property
    def episode_steps(self) -> int: ...
    @property
    def world(self) -> World: ...
    def render_svg(self, px_per_m: float = 60.0) -> str: ...
    def render_rgb(self, px_per_m: float = 60.0) -> npt.NDArray[np.uint8]:
        """An H x W x 3 uint8 image of the world, the robot and its beams."""

@final
class VecSim:
    """``num_envs`` environments stepped in parallel without the GIL; ``autoreset`` is
    ``"next-step"``, ``"same-step"`` or ``"disabled"``."""

    def __new__(
        cls,
        world: World,
        num_envs: int,
        settings: Optional[dict[str, Any]] = None,
        seed: int = 0,
        max_episode_steps: Optional[int] = None,
        autoreset: str = "next-step",
    ) -> VecSim: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def autoreset(self) -> str: ...
    def final_observations(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
        """Same-step mode: the last step's final observations (num_envs, p) and the mask of
        the copies whose episode it ended."""
    def observation_bounds(self) -> tuple[list[float], list[float]]: ...
    def action_bounds(self) -> tuple[list[float], list[float]]: ...
    def reset(
        self, seeds: Optional[Sequence[int]] = None, mask: Optional[Sequence[bool]] = None
    ) -> npt.NDArray[np.float64]:
        """Resets the copies where ``mask`` is true (all when None); returns (num_envs, p)."""
    def step(
        self, actions: _Floats
    ) -> tuple[
        npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_]
    ]:
        """(observations, rewards, terminated, truncated) of one step of every copy."""
    def render_svg(self, i: int = 0, px_per_m: float = 60.0) -> str: ...
    def render_rgb(self, i: int = 0, px_per_m: float = 60.0) -> npt.NDArray[np.uint8]: ...
    def poses(self) -> npt.NDArray[np.float64]:
        """(num_envs, 3): x, y, yaw of every copy."""

@final
class SparseExpansion:
    """Online sparse kernel regression: a Gaussian-kernel expansion f(x) = sum_n w_n k(d_n, x),
    one functional gradient step per sample, f <- f + step_size (y - f(x)) k(x, .), then KOMP
    pruning within the budget ``eps`` (squared RKHS norm)."""

    def __new__(
        cls,
        bandwidth: Union[float, Sequence[float]],
        dim: Optional[int] = None,
        outputs: int = 1,
        step_size: float = 0.5,
        eps: float = 1e-4,
        jitter: Optional[float] = None,
    ) -> SparseExpansion: ...
    def partial_fit(self, x: _Floats, y: _Floats) -> int:
        """One sample x (dim,), y (outputs,) or a number; returns the atoms pruned."""
    def fit(self, x: npt.ArrayLike, y: npt.ArrayLike) -> int:
        """Every row of x (n, dim) with y (n,) or (n, outputs), in order; returns the model order."""
    def predict(self, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """f at every row of x (n, dim): (n,) for one output, else (n, outputs)."""
    @property
    def model_order(self) -> int: ...
    def __len__(self) -> int: ...
    @property
    def dim(self) -> int: ...
    @property
    def outputs(self) -> int: ...
    @property
    def bandwidths(self) -> list[float]: ...
    @property
    def step_size(self) -> float: ...
    @property
    def eps(self) -> float: ...
    def atoms(self) -> npt.NDArray[np.float64]: ...
    def weights(self) -> npt.NDArray[np.float64]: ...
    def norm_sq(self) -> float: ...
    def save(self, path: _Path) -> None:
        """Saves kernel, atoms and weights in rkhs's versioned expansion file format."""
    @staticmethod
    def load(path: _Path, step_size: float = 0.5, eps: float = 1e-4, jitter: Optional[float] = None) -> SparseExpansion: ...
    def to_bytes(self) -> bytes:
        """The bytes of the expansion file ``save`` writes."""
    @staticmethod
    def from_bytes(data: bytes, step_size: float = 0.5, eps: float = 1e-4, jitter: Optional[float] = None) -> SparseExpansion:
        """A model from ``to_bytes``'s bytes (pickling and deepcopy go through these)."""
    def __reduce__(self) -> tuple[Any, tuple[bytes, float, float, float]]: ...

@final
class Policy:
    """A KNAF policy and its provenance (the policy files of the ``cargo xtask`` CLI)."""

    @staticmethod
    def load(path: _Path) -> Policy: ...
    def save(self, path: _Path) -> None: ...
    def to_bytes(self) -> bytes:
        """The bytes of the policy file ``save`` writes."""
    @staticmethod
    def from_bytes(data: bytes, label: str = "<bytes>") -> Policy:
        """A policy from a policy file's bytes (pickling, deepcopy, joblib and Ray go
        through these)."""
    def __reduce__(self) -> tuple[Any, tuple[bytes, str]]: ...
    def __eq__(self, value: object, /) -> bool:
        """Equal when the policy files' bytes are (model and provenance)."""
    def __hash__(self) -> int: ...
    def act(self, obs: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """pi(s), clipped: (p,) -> (q,), (n, p) -> (n, q)."""
    def value(self, obs: npt.ArrayLike) -> Union[float, npt.NDArray[np.float64]]:
        """V(s): (p,) -> float, (n, p) -> (n,)."""
    @property
    def model_order(self) -> int: ...
    @property
    def state_dim(self) -> int: ...
    @property
    def action_dim(self) -> int: ...
    @property
    def action_bounds(self) -> tuple[list[float], list[float]]: ...
    def atoms(self) -> npt.NDArray[np.float64]: ...
    @property
    def provenance(self) -> dict[str, Any]:
        """source, seed, steps, crate_version, sim (TOML text), config (TOML text or None)."""
    @property
    def summary(self) -> Optional[dict[str, Any]]:
        """For a policy returned by train: world, seed, steps, finish, model_order, loss,
        test_reward, wall_s, interventions (training commands the shield replaced, with a
        [shielded_training] table; else 0)."""
    def evaluate(
        self,
        world: _WorldArg,
        steps: int = 1000,
        seed: int = 0,
        sim: Optional[dict[str, Any]] = None,
        shield: Union[None, bool, dict[str, Any]] = None,
    ) -> dict[str, Any]:
        """The authors' test protocol (as ``cargo xtask eval``): reward, crashes, steps,
        coverage (distinct 0.5 m cells visited); behind a scan shield (True: the policy's
        ``[shield]`` table or the defaults; or a dict of settings) also shield_replaced and
        shield_replaced_share (of the steps)."""

@final
class Shield:
    """The scan shield (sim2d::Shield) for scans from anywhere: replaces a turn rate when no
    manoeuvre from where it leads stays clear of the scan's hits for the look-ahead."""

    def __new__(
        cls, settings: Optional[dict[str, Any]] = None, sim: Optional[dict[str, Any]] = None
    ) -> Shield:
        """``settings``: horizon (steps), margin (m), cell (m), rays, candidates, max_range (m),
        unseen_is_free, pass_fraction (of the horizon), fine, corners; ``sim``: the ``[sim]`` keys of the robot and
        crash distance."""
    @property
    def angles(self) -> npt.NDArray[np.float64]:
        """The ray angles of the scan ``filter`` takes (radians, robot frame)."""
    @property
    def max_range(self) -> float: ...
    @property
    def settings(self) -> dict[str, Any]: ...
    def reset(self) -> None:
        """Forgets the manoeuvre under way (a new episode, or the robot was moved)."""
    def filter(self, scan: Union[Sequence[float], npt.NDArray[np.float64]], action: float) -> tuple[float, bool, int]:
        """(turn rate to apply, whether it differs from ``action`` clipped to the turn limit,
        steps its manoeuvre stays clear: 0 when the last resort chose). ``inf``/``nan`` ranges
        are no return; a range of 0 is a hit at the robot."""
    def scan(self, world: World, pose: tuple[float, float, float]) -> npt.NDArray[np.float64]:
        """The shield's own noiseless scan of ``world`` from ``pose``."""
    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any], Optional[dict[str, Any]]]]:
        """Pickling and deepcopy: the settings and sim dict; the copy starts as after reset()."""

def train(
    world: _WorldArg,
    config: Union[None, _Path, dict[str, Any]] = None,
    *,
    seed: Optional[int] = None,
    max_steps: Optional[int] = None,
    out: Optional[_Path] = None,
    init: Optional[Policy] = None,
    progress: Optional[Callable[[dict[str, Any]], Optional[bool]]] = None,
) -> Policy:
    """Trains a KNAF policy exactly as ``cargo xtask train`` does (the same bytes)."""

def compose(
    policies: Sequence[Policy],
    method: str = "blend",
    *,
    eps: Optional[float] = None,
    ridge: Optional[float] = None,
    seed: int = 0,
    progress: Optional[Callable[[dict[str, Any]], Optional[bool]]] = None,
) -> Policy:
    """Composes policies: "blend", "sequential", "single-pass" or "least-squares".

    `progress` gets {"stage": "targets" | "solve", "done", "total", "atoms"} as the work goes
    on and stops it by returning False (RuntimeError); Ctrl-C stops it (KeyboardInterrupt)."""
