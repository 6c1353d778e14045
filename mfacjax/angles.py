"""Angle helpers shared by controllers, observers and guidance (the kernel lives in :mod:`mfacjax.trig`)."""

from __future__ import annotations

from mfacjax.trig import wrap_pi

__all__ = ["wrap_pi"]
