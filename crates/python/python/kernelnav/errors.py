"""The exceptions kernelnav raises: one class per family of error under :class:`Error`, each
also a subclass of the builtin exception that code written before them catches (a
``FormatError`` is a ``ValueError``, a ``DivergenceError`` a ``RuntimeError``, a
``FileMissingError`` a ``FileNotFoundError``), so ``except ValueError`` goes on working.

The message is the Rust library's own, the same text the ``cargo xtask`` CLI prints, naming the
file, field or parameter at fault."""


class Error(Exception):
    """The base of every kernelnav error."""


class ParameterError(Error, ValueError):
    """A bad argument: a shape, a value outside its domain, a NaN (the parameter is named)."""


class SizeError(Error, MemoryError):
    """A size no machine could hold, refused before anything was allocated."""


class FormatError(Error, ValueError):
    """A policy, checkpoint or expansion file (or bytes) that is corrupt, of another kind or of
    an unsupported version."""


class WorldError(Error, ValueError):
    """A world that does not parse or validate (the file and the problem are named)."""


class ConfigError(Error, ValueError):
    """A training config or simulator setting that does not parse or is outside its domain."""


class ComposeError(Error, ValueError):
    """Policies that cannot be composed, or composition settings outside their domain."""


class DivergenceError(Error, RuntimeError):
    """Training diverged: a value that is not finite or ran away (names the step size to
    lower)."""


class StoppedError(Error, RuntimeError):
    """A run stopped by its progress callback."""


class FileMissingError(Error, FileNotFoundError):
    """A file that does not exist."""


class FilePermissionError(Error, PermissionError):
    """A file that may not be read or written."""


class FileIOError(Error, OSError):
    """Any other failure to read or write a file."""


__all__ = [
    "ComposeError",
    "ConfigError",
    "DivergenceError",
    "Error",
    "FileIOError",
    "FileMissingError",
    "FilePermissionError",
    "FormatError",
    "ParameterError",
    "SizeError",
    "StoppedError",
    "WorldError",
]
