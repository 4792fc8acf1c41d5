"""kernelnav: the composable-kernels workspace from Python.

- Gymnasium environments for the paper's four worlds (``kernelnav/Round-v0``,
  ``kernelnav/Maze-v0``, ``kernelnav/Circuit2-v0``, ``kernelnav/Circuit1-v0``) and any world
  file (``kernelnav/World-v0`` with ``world=PATH``), registered on import, plus a vector
  environment that steps many copies in parallel in Rust (``gymnasium.make_vec``).
- :class:`SparseExpansion`: online sparse kernel regression (Gaussian kernel, KOMP pruning).
- :class:`Policy`, :func:`train`, :func:`compose`: KNAF policies and their files, the same
  files as the ``cargo xtask`` CLI.
- :mod:`kernelnav.errors`: one exception class per family of error under
  :class:`kernelnav.Error`, each also the builtin (``ValueError``, ``RuntimeError``,
  ``OSError``, ``MemoryError``) that code written before them catches.
- :class:`Shield`: the scan shield, a safety filter for any controller's turn rate given a
  360-ray scan; the environments take ``shield=True`` to put it in front of the robot.

Every computation runs in the Rust crates (sim2d, rkhs, knaf, compose, lab); this package is a
thin binding.
"""

from kernelnav._native import (
    Policy,
    Shield,
    SparseExpansion,
    World,
    __version__,
    compose,
    paper_world_toml,
    paper_worlds,
    train,
)
from kernelnav.envs import PAPER_ENV_IDS, KernelNavEnv, KernelNavVectorEnv, register_envs
from kernelnav.errors import (
    ComposeError,
    ConfigError,
    DivergenceError,
    Error,
    FileIOError,
    FileMissingError,
    FilePermissionError,
    FormatError,
    ParameterError,
    SizeError,
    StoppedError,
    WorldError,
)

register_envs()

__all__ = [
    "ComposeError",
    "ConfigError",
    "DivergenceError",
    "Error",
    "FileIOError",
    "FileMissingError",
    "FilePermissionError",
    "FormatError",
    "KernelNavEnv",
    "KernelNavVectorEnv",
    "PAPER_ENV_IDS",
    "ParameterError",
    "Policy",
    "Shield",
    "SizeError",
    "SparseExpansion",
    "StoppedError",
    "World",
    "WorldError",
    "__version__",
    "compose",
    "paper_world_toml",
    "paper_worlds",
    "register_envs",
    "train",
]
