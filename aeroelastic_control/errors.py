"""Exceptions shared by the whole package.

Every error a user can cause by bad input is a :class:`ConfigError` (a
``ValueError``) whose message names the offending parameter or key, so that
command-line front ends can print it without a traceback and exit with 2.
"""

from __future__ import annotations


class AeroelasticError(Exception):
    """Base class of the package's own errors."""


class ConfigError(AeroelasticError, ValueError):
    """Invalid parameter, option or scenario key (message names it)."""


class DataError(AeroelasticError, ValueError):
    """Bad or insufficient data (a bag without states, a damaged file); the message says what is missing."""


class ControllerError(AeroelasticError, RuntimeError):
    """A controller could not produce a command."""
