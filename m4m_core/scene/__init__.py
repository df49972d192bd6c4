"""Shelf scenes: the model, its readers and writers, validation and random generation."""

from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape

__all__ = ['ObjectKind', 'Scene', 'SceneError', 'SceneObject', 'Shape']
