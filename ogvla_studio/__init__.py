"""ogvla-studio: the browser workbench, Rerun logging and the command line around `ogvla_model`."""

from .client import connect

__all__ = ["connect"]
