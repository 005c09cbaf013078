"""Scenes: frozen, validated, TOML-serialisable descriptions of one segregation problem."""

from ._scene import Layer, Scene, builtin_scenes

__all__ = ["Layer", "Scene", "builtin_scenes"]
