"""Exceptions that carry a message meant for the user (the CLI prints it, exit 2)."""

from __future__ import annotations

__all__ = ["HexalignError", "KinematicsError"]


class HexalignError(Exception):
    """An input or a request the workbench cannot honour; the message says why and what fixes it."""


class KinematicsError(HexalignError):
    """A pose or leg-length set that is out of the stroke window, singular or unreachable."""
