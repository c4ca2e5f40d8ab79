"""What one world of the scene is made of: :class:`SceneSpec`, plain data (the standard library only, so that
:mod:`monopick.sim.config` can hold one without loading the simulator; :mod:`monopick.sim.scene` builds it)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SceneSpec:
    """Geometry, materials and drive gains of one world. Lengths in m, masses in kg, colours sRGB in [0, 1] (Newton's
    convention: both renderers linearise them for shading)."""

    table_size: float = 0.8
    """Side of the square table top."""
    table_thickness: float = 0.05
    """Thickness of the table top slab."""
    table_height: float = 0.75
    """Height of the table top above the floor."""
    table_distance: float = 0.8
    """Distance from the robot base to the table centre along +y."""
    stand_radius: float = 0.1
    """Radius of the cylindrical stand under the robot base."""
    white_size: float = 0.040
    """Side of the white cube (the one to pick), S_a in the paper."""
    purple_size: float = 0.075
    """Side of the purple cube (the one to stack on), S_b in the paper."""
    cube_density: float = 600.0
    """Density of both cubes [kg/m^3]: 38 g white, 253 g purple."""
    friction: float = 1.0
    """Coulomb friction coefficient of the cubes, fingers and table."""
    white_color: tuple[float, float, float] = (0.9, 0.9, 0.9)
    purple_color: tuple[float, float, float] = (1.0, 0.0, 1.0)
    table_color: tuple[float, float, float] = (0.55, 0.38, 0.22)
    stand_color: tuple[float, float, float] = (0.25, 0.25, 0.28)
    floor_color: tuple[float, float, float] = (0.3, 0.32, 0.35)
    robot_color: tuple[float, float, float] = (0.62, 0.66, 0.72)
    hand_color: tuple[float, float, float] = (0.15, 0.15, 0.15)
    default_arm_q: tuple[float, ...] = (-1.3959, -1.7157, -1.4076, -1.5868, 1.5845, 1.3615)
    """Default arm joint angles [rad] (the authors' task)."""
    finger_open: float = 0.04
    """Finger joint position when open [m]; each finger travels 0 .. 0.04."""
    arm_stiffness: tuple[float, ...] = (8000.0, 8000.0, 4000.0, 1000.0, 1000.0, 1000.0)
    """Joint position-drive stiffness of the arm [N m / rad]."""
    arm_damping: tuple[float, ...] = (400.0, 400.0, 200.0, 40.0, 40.0, 40.0)
    """Joint velocity-drive gain of the arm [N m s / rad] (it tracks the IK's joint velocity)."""
    arm_armature: float = 0.1
    """Rotor inertia added to every arm joint [kg m^2]; steadies the stiff drives."""
    finger_stiffness: float = 2000.0
    """Finger position-drive stiffness [N/m]; saturates at the URDF effort limit (20 N)."""
    finger_damping: float = 40.0
    """Finger position-drive damping [N s/m]."""
    finger_armature: float = 0.5
    """Inertia added to each finger dof [kg]. MuJoCo's soft contacts leak a fraction of the unconstrained
    acceleration: a 20 N drive on a 15 g finger would push through the cube; on 0.5 kg it sinks < 1 mm."""

    @property
    def table_center(self) -> tuple[float, float, float]:
        """Centre of the table-top surface."""
        return (0.0, self.table_distance, 0.0)
