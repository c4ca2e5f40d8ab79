"""The pick-and-stack scene as a batched Newton model.

Every world holds the same scene, and all worlds share one frame: the robot's ``base_link`` sits at the world
origin with identity orientation, so world coordinates *are* robot-base coordinates (the CPE observation frame).
Worlds are separated by Newton's world index, not by spacing.

Layout of one world (metres, base frame, z up):

- the robot (``scenes/ur10_franka_hand.urdf``) on a stand whose top is flush with the table top at ``z = 0``;
- a table top of ``table_size`` x ``table_size`` centred ``table_distance`` in front of the base along +y
  (the direction the default arm pose reaches);
- a white cube (side ``white_size``) and a purple cube (side ``purple_size``) as free bodies on the table;
- a floor plane ``table_height`` below the table top.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import newton
import numpy as np
import warp as wp
from newton.solvers import SolverMuJoCo

from ..kernels.layout import ARM_DOFS, WorldLayout
from .scene_spec import SceneSpec

ROBOT_URDF = "ur10_franka_hand.urdf"
"""File name of the robot description inside :mod:`monopick.scenes`."""

ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


def robot_urdf_path() -> str:
    """Absolute path of the robot URDF shipped in :mod:`monopick.scenes`."""
    return str(resources.files("monopick.scenes") / ROBOT_URDF)


@dataclass(frozen=True)
class SceneIndex:
    """Per-world layout of the finalized model: local indices, identical in every world.

    Body ``b`` of world ``w`` is global body ``w * bodies_per_world + b``; the same holds for joint coordinates
    (``coords_per_world``) and joint dofs (``dofs_per_world``). The robot's joints have one coordinate per dof, so
    ``arm_dofs`` and ``finger_dofs`` index both; :meth:`layout` is the same for the kernels.
    """

    bodies_per_world: int
    coords_per_world: int
    dofs_per_world: int
    grip_site: int
    left_tip: int
    right_tip: int
    camera: int
    white: int
    purple: int
    arm_dofs: tuple[int, ...]
    """The arm's joints in :data:`ARM_JOINTS` order: consecutive coordinates (and dofs)."""
    finger_dofs: tuple[int, int]
    """The left and the right finger's joint."""
    white_coord: int
    """First joint coordinate of the white cube's free joint (3 position, 4 quaternion xyzw)."""
    purple_coord: int
    white_dof: int
    """First joint dof of the white cube's free joint (3 linear, 3 angular)."""
    purple_dof: int

    def layout(self) -> WorldLayout:
        """The same indices as the struct every kernel reads."""
        layout = WorldLayout()
        layout.bodies_per_world, layout.coords_per_world = self.bodies_per_world, self.coords_per_world
        layout.dofs_per_world, layout.arm_first = self.dofs_per_world, self.arm_dofs[0]
        layout.finger_left, layout.finger_right = self.finger_dofs
        layout.white_body, layout.purple_body, layout.grip_body = self.white, self.purple, self.grip_site
        layout.left_tip_body, layout.right_tip_body, layout.camera_body = self.left_tip, self.right_tip, self.camera
        layout.white_coord, layout.purple_coord = self.white_coord, self.purple_coord
        return layout


def _world_template(spec: SceneSpec) -> tuple[newton.ModelBuilder, dict[str, int], dict[str, list[int]]]:
    """One world's builder and the local body indices that matter."""
    builder = newton.ModelBuilder()
    SolverMuJoCo.register_custom_attributes(builder)
    builder.default_shape_cfg.mu = spec.friction

    builder.add_urdf(
        robot_urdf_path(),
        xform=wp.transform_identity(),
        floating=False,
        enable_self_collisions=False,
        collapse_fixed_joints=False,
    )
    robot_bodies = builder.body_count
    for shape, body in enumerate(builder.shape_body):
        label = builder.body_label[body]
        is_hand = "hand" in label or "finger" in label
        builder.shape_color[shape] = spec.hand_color if is_hand else spec.robot_color

    dof_names = [label.rsplit("/", 1)[-1] for label in builder.joint_label]
    joint_of = {name: j for j, name in enumerate(dof_names)}
    arm_dofs = [builder.joint_qd_start[joint_of[n]] for n in ARM_JOINTS]
    finger_dofs = [builder.joint_qd_start[joint_of[n]] for n in FINGER_JOINTS]
    for dof, q0, ke, kd in zip(arm_dofs, spec.default_arm_q, spec.arm_stiffness, spec.arm_damping, strict=True):
        builder.joint_q[dof] = q0
        builder.joint_target_q[dof] = q0
        builder.joint_target_ke[dof] = ke
        builder.joint_target_kd[dof] = kd
        builder.joint_armature[dof] = spec.arm_armature
        # The velocity drive follows the IK's joint velocity, so the position drive's damping does not lag it.
        builder.joint_target_mode[dof] = int(newton.JointTargetMode.POSITION_VELOCITY)
    for dof in finger_dofs:
        builder.joint_q[dof] = spec.finger_open
        builder.joint_target_q[dof] = spec.finger_open
        builder.joint_target_ke[dof] = spec.finger_stiffness
        builder.joint_target_kd[dof] = spec.finger_damping
        builder.joint_armature[dof] = spec.finger_armature
        builder.joint_target_mode[dof] = int(newton.JointTargetMode.POSITION)

    # The stiff drives hold their targets only if they need not also carry the arm's weight.
    gravcomp = builder.custom_attributes["mujoco:gravcomp"]
    if gravcomp.values is None:
        gravcomp.values = {}
    for body in range(robot_bodies):
        gravcomp.values[body] = 1.0

    bodies = {
        name: next(i for i, label in enumerate(builder.body_label) if label.endswith("/" + name))
        for name in ("grip_site", "panda_leftfinger_tip", "panda_rightfinger_tip", "camera_link")
    }

    table_cfg = newton.ModelBuilder.ShapeConfig(mu=spec.friction)
    half_table = 0.5 * spec.table_size
    tx, ty, _ = spec.table_center
    builder.add_shape_box(
        -1,
        xform=wp.transform((tx, ty, -0.5 * spec.table_thickness), wp.quat_identity()),
        hx=half_table,
        hy=half_table,
        hz=0.5 * spec.table_thickness,
        cfg=table_cfg,
        color=spec.table_color,
        label="table",
    )
    legs_height = spec.table_height - spec.table_thickness
    builder.add_shape_box(
        -1,
        xform=wp.transform((tx, ty, -spec.table_thickness - 0.5 * legs_height), wp.quat_identity()),
        hx=half_table - 0.05,
        hy=half_table - 0.05,
        hz=0.5 * legs_height,
        cfg=table_cfg,
        color=spec.table_color,
        label="table_base",
    )
    builder.add_shape_cylinder(
        -1,
        xform=wp.transform((0.0, 0.0, -0.5 * spec.table_height), wp.quat_identity()),
        radius=spec.stand_radius,
        half_height=0.5 * spec.table_height,
        cfg=table_cfg,
        color=spec.stand_color,
        label="stand",
    )

    cube_cfg = newton.ModelBuilder.ShapeConfig(mu=spec.friction, density=spec.cube_density)
    for name, size, color, y_offset in (
        ("white", spec.white_size, spec.white_color, -0.1),
        ("purple", spec.purple_size, spec.purple_color, 0.1),
    ):
        body = builder.add_body(
            xform=wp.transform((tx, ty + y_offset, 0.5 * size), wp.quat_identity()), label=f"{name}_cube"
        )
        half = 0.5 * size
        builder.add_shape_box(body, hx=half, hy=half, hz=half, cfg=cube_cfg, color=color, label=f"{name}_cube")
        bodies[name] = body
    return builder, bodies, {"arm_dofs": arm_dofs, "finger_dofs": finger_dofs}


def build_scene(num_worlds: int, spec: SceneSpec | None = None, device: str | None = None):
    """Finalize a model with ``num_worlds`` copies of the scene.

    Returns:
        ``(model, index)``: the :class:`newton.Model` on ``device`` and its :class:`SceneIndex`.
    """
    spec = spec or SceneSpec()
    template, bodies, dofs = _world_template(spec)
    builder = newton.ModelBuilder()
    SolverMuJoCo.register_custom_attributes(builder)
    builder.replicate(template, num_worlds)
    builder.add_ground_plane(height=-spec.table_height, color=spec.floor_color)
    model = builder.finalize(device=device)

    joint_coord = {j: template.joint_q_start[j] for j in range(template.joint_count)}
    joint_dof = {j: template.joint_qd_start[j] for j in range(template.joint_count)}
    joint_of_body = {template.joint_child[j]: j for j in range(template.joint_count)}
    white_joint, purple_joint = joint_of_body[bodies["white"]], joint_of_body[bodies["purple"]]
    # Revolute and prismatic joints have one coordinate per dof, so while the robot's joints come first their
    # coordinate and dof indices agree; the kernels read the arm as ARM_DOFS consecutive joints.
    arm_dofs, finger_dofs = tuple(dofs["arm_dofs"]), tuple(dofs["finger_dofs"])
    if max(arm_dofs + finger_dofs) >= min(joint_coord[white_joint], joint_dof[white_joint]):
        raise RuntimeError("scene layout: robot joints are expected before the cubes' free joints")
    if len(arm_dofs) != ARM_DOFS or arm_dofs != tuple(range(arm_dofs[0], arm_dofs[0] + ARM_DOFS)):
        raise RuntimeError(f"scene layout: expected {ARM_DOFS} consecutive arm joints, got dofs {arm_dofs}")
    index = SceneIndex(
        bodies_per_world=template.body_count,
        coords_per_world=template.joint_coord_count,
        dofs_per_world=template.joint_dof_count,
        grip_site=bodies["grip_site"],
        left_tip=bodies["panda_leftfinger_tip"],
        right_tip=bodies["panda_rightfinger_tip"],
        camera=bodies["camera_link"],
        white=bodies["white"],
        purple=bodies["purple"],
        arm_dofs=arm_dofs,
        finger_dofs=finger_dofs,
        white_coord=joint_coord[white_joint],
        purple_coord=joint_coord[purple_joint],
        white_dof=joint_dof[white_joint],
        purple_dof=joint_dof[purple_joint],
    )
    if model.body_count != num_worlds * index.bodies_per_world:
        raise RuntimeError("scene layout: every body must belong to a world")
    return model, index


def default_joint_q(spec: SceneSpec) -> np.ndarray:
    """Default robot joint positions (6 arm angles [rad], 2 finger openings [m]), shape (8,)."""
    return np.array([*spec.default_arm_q, spec.finger_open, spec.finger_open], dtype=np.float32)
