"""Collision checking for planning: primitive geometry, object-object checks, the arm."""

from m4m_core.collision.arm_exact import ExactArmChecker
from m4m_core.collision.arm_spheres import ArmSphereModel, SphereModelOptions
from m4m_core.collision.arm_world import (
    ROBOT_BODY_ID,
    VIRTUAL_TABLE_ID,
    ArmCollisionOptions,
    Attachment,
    virtual_table,
)
from m4m_core.collision.objects import ObjectCollisionChecker, default_static_ids, support_ids
from m4m_core.collision.primitives import PrimitiveSet, SphereCover, cover_box, cover_cylinder

__all__ = [
    'ROBOT_BODY_ID',
    'VIRTUAL_TABLE_ID',
    'ArmCollisionOptions',
    'ArmSphereModel',
    'Attachment',
    'ExactArmChecker',
    'ObjectCollisionChecker',
    'PrimitiveSet',
    'SphereCover',
    'SphereModelOptions',
    'cover_box',
    'cover_cylinder',
    'default_static_ids',
    'support_ids',
    'virtual_table',
]
