"""Where each world's bodies and joints sit in Newton's flat per-model arrays: the one description every kernel reads.

Every world holds the same scene, so a local index is enough: body ``b`` of world ``w`` is global body
``w * bodies_per_world + b``, and the same holds for joint coordinates (``coords_per_world``) and joint dofs
(``dofs_per_world``). The arm's :data:`ARM_DOFS` revolute joints are consecutive from ``arm_first``; revolute and
prismatic joints have one coordinate per dof, so for the robot's joints a coordinate index is also a dof index.
``monopick.sim.scene.build_scene`` checks both facts when it fills this struct.
"""

import warp as wp

ARM_DOFS = wp.constant(6)
"""Revolute joints of the UR10 arm: the differential IK solves a 6 x 6 system for them."""


@wp.struct
class WorldLayout:
    """Local indices of one world, identical in every world."""

    bodies_per_world: int
    coords_per_world: int
    dofs_per_world: int
    arm_first: int
    """First arm joint (coordinate and dof); the arm's joints are ``arm_first .. arm_first + ARM_DOFS - 1``."""
    finger_left: int
    """Joint (coordinate and dof) of the left finger."""
    finger_right: int
    white_body: int
    purple_body: int
    grip_body: int
    """The grip site (CPE) between the finger tips."""
    left_tip_body: int
    right_tip_body: int
    camera_body: int
    white_coord: int
    """First joint coordinate of the white cube's free joint (3 position, 4 quaternion x, y, z, w)."""
    purple_coord: int


@wp.func
def body_position(body_q_in: wp.array(dtype=wp.transform), world: int, body: int, layout: WorldLayout) -> wp.vec3:
    """World-frame position of local body ``body`` of ``world``."""
    return wp.transform_get_translation(body_q_in[world * layout.bodies_per_world + body])
