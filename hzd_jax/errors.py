"""Typed errors of bad input. Library code raises these; only the command line (hzd_jax.cli.main)
turns them into a one-line message on stderr and a non-zero exit. Each message names the file,
key or value and what was expected.

HzdError is a ValueError, so callers that catch ValueError keep working.
"""

from __future__ import annotations


class HzdError(ValueError):
    """Bad input to hzd_jax: the message names the file / key / value and what was expected."""


class ConfigError(HzdError):
    """A config file is malformed; the message names the file, the key and what was expected."""


class GaitFileError(HzdError):
    """A gait or library file is missing, malformed, or built for another model."""


class InputError(HzdError):
    """A command-line value is out of range (not finite, negative, outside the library's box...)."""


class OutputPathError(HzdError):
    """An output path cannot be written (it is a file where a folder is expected, or not writable)."""


class RunDirError(HzdError):
    """A run directory is missing, half-written, or belongs to another config or library."""


class SizeError(HzdError):
    """A job is too large for this machine (rollouts, memory)."""


__all__ = ["HzdError", "ConfigError", "GaitFileError", "InputError", "OutputPathError", "RunDirError", "SizeError"]
