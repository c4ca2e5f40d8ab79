"""The batched pick-and-stack environment.

Contract (N = ``num_envs``, H = W = ``image_size``, K = :data:`STATE_DIM`; every tensor lives on ``env.device``)::

    obs = env.reset()
    obs["rgb"]    uint8   (N, 3, H, W)  eye-in-hand camera
    obs["cpe"]    float32 (N, 3)        grip-site position in the robot-base frame [m] (pytorch-kinematics FK)
    obs["state"]  float32 (N, K)        privileged state, layout in :mod:`monopick.kernels.observe`
    obs["depth"]  float32 (N, H, W)     only with ``EnvConfig(depth=True)``: inspection, never a policy input
    obs, reward, terminated, truncated, info = env.step(actions)   # actions float32 (N, 7) in [-1, 1]

Actions: ``actions[:, :3]`` move the grip site by ``action_scale[:3]`` metres per step along the base axes,
``actions[:, 3:6]`` turn it by ``action_scale[3:]`` radians about them (axis-angle), ``actions[:, 6] >= 0`` opens the
gripper and ``< 0`` closes it. Values outside [-1, 1] are clipped. Damped-least-squares IK on pytorch-kinematics
Jacobians (:mod:`monopick.kernels.control`) turns the pose change into arm joint position and velocity targets
(each joint's step capped by its velocity limit), which MuJoCo-Warp's drives follow for ``physics_substeps`` steps.

Automatic resets: a world whose episode ends (``terminated``: stacked; ``truncated``: time limit or blown-up physics)
is reset inside :meth:`PickPlaceEnv.step`. For such a world the returned ``obs`` is the first observation of its
next episode, while ``reward``, ``terminated``, ``truncated`` and every ``info`` entry describe the step that ended
the old one (``info["episode_steps"]``, ``info["episode_return"]`` and the phase flags are the finished episode's).

The returned tensors are the environment's own buffers, rewritten by the next call: clone what you keep.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco_warp
import newton
import numpy as np
import torch
import warp as wp
from newton.solvers import SolverMuJoCo

from .config import EnvConfig
from .kernels.control import ControlParams, actions_to_targets, vec6
from .kernels.episode import EpisodeParams, update_episodes
from .kernels.observe import STATE_DIM, gather_observations
from .kernels.reset import ResetParams, mask_articulations, reset_worlds
from .kernels.reward import RewardParams, compute_reward
from .kinematics import GripKinematics
from .render import make_camera
from .scene import SceneIndex, build_scene, default_joint_q

ACTION_DIM = 7
ROBOT_DOFS = 8
"""Arm joints then the two fingers, first in every world's joint coordinates."""
INFO_KEYS = (
    "grasped",
    "lifted_aligned",
    "stacked",
    "r_dis",
    "r_lif",
    "r_ali",
    "r_sta",
    "episode_steps",
    "episode_return",
    "physics_resets",
    "final_state",
)


def make_solver(model: newton.Model, use_mujoco_cpu: bool = False) -> SolverMuJoCo:
    """Newton's MuJoCo solver as this scene needs it: elliptic friction cones with a high impedance ratio hold a
    grasp without slip; contact and constraint budgets per world fit two cubes, two fingers and the table."""
    solver = SolverMuJoCo(
        model,
        use_mujoco_cpu=use_mujoco_cpu,
        solver="newton",
        integrator="implicitfast",
        cone="elliptic",
        impratio=10.0,
        iterations=20,
        ls_iterations=10,
        nconmax=64,
        njmax=256,
    )
    if solver.mjw_model is not None:
        # The line search sometimes stops at its 10 iterations while a grasp is squeezed; the solution is still
        # used (the expert stacks 150/150) and a printf per world and step would bury every log.
        solver.mjw_model.opt.warn_overflow &= ~int(mujoco_warp.OverflowType.LS_ITERATIONS)
    return solver


def control_params(cfg: EnvConfig, index: SceneIndex, arm_step_limit: Sequence[float]) -> ControlParams:
    """The control kernel's scaling and limits; ``arm_step_limit`` is each arm joint's largest step [rad]."""
    p = ControlParams()
    p.action_scale, p.step_limit = vec6(*cfg.action_scale), vec6(*arm_step_limit)
    p.damping, p.policy_dt, p.finger_open = cfg.ik_damping, cfg.policy_dt, cfg.scene.finger_open
    p.coords_per_world, p.dofs_per_world = index.coords_per_world, index.dofs_per_world
    return p


def reward_params(cfg: EnvConfig) -> RewardParams:
    """The reward kernel's constants from a config."""
    spec, p = cfg.scene, RewardParams()
    p.white_size, p.purple_size, p.table_z = spec.white_size, spec.purple_size, spec.table_center[2]
    p.alpha, p.gamma, p.lift_clip = cfg.reward_alpha, cfg.reward_gamma, cfg.lift_clip
    p.stack_xy_tol, p.stack_z_tol = cfg.stack_xy_tol, cfg.stack_z_tol
    p.w_dis, p.w_lif, p.w_ali, p.w_sta = cfg.reward_weights
    return p


def episode_params(cfg: EnvConfig) -> EpisodeParams:
    """The episode kernel's thresholds from a config."""
    p = EpisodeParams()
    p.hold_distance, p.lift_min, p.align_z_band = cfg.hold_distance, cfg.lift_min, cfg.align_z_band
    p.release_distance, p.max_body_speed, p.max_steps = cfg.release_distance, cfg.max_body_speed, cfg.episode_length
    return p


def reset_params(cfg: EnvConfig, index: SceneIndex) -> ResetParams:
    """The reset kernel's distribution and joint layout from a config and the scene's index."""
    spec, p = cfg.scene, ResetParams()
    p.table_x, p.table_y, p.table_z = spec.table_center
    p.xy_range, p.yaw_range, p.min_separation = cfg.cube_xy_range, cfg.cube_yaw_range, cfg.min_cube_separation
    p.white_size, p.purple_size, p.joint_noise = spec.white_size, spec.purple_size, cfg.joint_noise
    p.coords_per_world, p.dofs_per_world = index.coords_per_world, index.dofs_per_world
    p.white_coord, p.purple_coord, p.robot_dofs = index.white_coord, index.purple_coord, ROBOT_DOFS
    p.seed = cfg.seed
    return p


class PickPlaceEnv:
    """N UR10 + Franka-hand worlds picking the white cube and stacking it on the purple one (see module doc)."""

    action_dim = ACTION_DIM
    state_dim = STATE_DIM

    def __init__(self, cfg: EnvConfig | None = None) -> None:
        cfg = cfg or EnvConfig()
        cfg.validate()
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.image_size = cfg.image_size
        self.wp_device = wp.get_device(cfg.resolved_device())
        self.device = torch.device(wp.device_to_torch(self.wp_device))

        with wp.ScopedDevice(self.wp_device):
            self.model, self.index = build_scene(cfg.num_envs, cfg.scene, device=self.wp_device)
            self._init_physics()
            self._init_buffers()
            self._init_params()
            self.kinematics = GripKinematics(self.device)
            self.camera = make_camera(
                cfg.renderer, self.model, cfg.image_size, cfg.image_size, cfg.fov_deg, cfg.depth, cfg.shadows
            )
            self._graph = self._capture_physics() if self.wp_device.is_cuda else None
        self._needs_reset = True

    # ----------------------------------------------------------------------------------------------------------
    # construction

    def _init_physics(self) -> None:
        n = self.num_envs
        self.solver = make_solver(self.model)
        self.state = self.model.state()
        self.control = self.model.control()
        self.substep_dt = self.cfg.policy_dt / self.cfg.physics_substeps
        idx = self.index
        if idx.arm_dofs != tuple(range(6)) or idx.finger_dofs != (6, 7) or idx.arm_coords != idx.arm_dofs:
            raise RuntimeError("scene layout: expected arm dofs 0..5 and finger dofs 6, 7 in every world")
        # Zero-copy torch views of Newton's flat arrays, one row per world.
        self.joint_q = wp.to_torch(self.state.joint_q).view(n, idx.coords_per_world)
        self.joint_qd = wp.to_torch(self.state.joint_qd).view(n, idx.dofs_per_world)
        self.joint_target = wp.to_torch(self.control.joint_target_q).view(n, idx.coords_per_world)
        self.joint_target_velocity = wp.to_torch(self.control.joint_target_qd).view(n, idx.dofs_per_world)
        self.arm_step_limit = self.model.joint_velocity_limit.numpy()[:6] * self.cfg.policy_dt
        self.articulations_per_world = self.model.articulation_count // n

    def _init_buffers(self) -> None:
        n, s, dev = self.num_envs, self.image_size, self.device

        def zeros(*shape: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.zeros(*shape, dtype=dtype, device=dev)

        self.obs = {"rgb": zeros(n, 3, s, s, dtype=torch.uint8), "cpe": zeros(n, 3), "state": zeros(n, STATE_DIM)}
        if self.cfg.depth:
            self.obs["depth"] = zeros(n, s, s)
        self.reward = zeros(n)
        self.terminated = zeros(n, dtype=torch.bool)
        self.truncated = zeros(n, dtype=torch.bool)
        self.done = zeros(n, dtype=torch.bool)
        self.info = {
            "grasped": zeros(n, dtype=torch.bool),
            "lifted_aligned": zeros(n, dtype=torch.bool),
            "stacked": zeros(n, dtype=torch.bool),
            "r_dis": zeros(n),
            "r_lif": zeros(n),
            "r_ali": zeros(n),
            "r_sta": zeros(n),
            "episode_steps": zeros(n, dtype=torch.int32),
            "episode_return": zeros(n),
            "physics_resets": zeros(n, dtype=torch.int32),
            "final_state": zeros(n, STATE_DIM),
        }
        # Persistent per-episode counters and flags (the info entries are per-step reports of these).
        self._steps = zeros(n, dtype=torch.int32)
        self._return = zeros(n)
        self._grasped = zeros(n, dtype=torch.bool)
        self._lifted_aligned = zeros(n, dtype=torch.bool)
        self._stacked = zeros(n, dtype=torch.bool)
        self._episode_count = zeros(n, dtype=torch.int32)
        self._camera_poses = wp.zeros(n, dtype=wp.transform)
        self._articulation_mask = wp.zeros(self.model.articulation_count, dtype=wp.bool)
        self._default_robot_q = wp.array(default_joint_q(self.cfg.scene), dtype=float)
        self._jacobian = zeros(n, 6, 6)
        self.action_scale = torch.tensor(self.cfg.action_scale, device=dev)
        self._wp = {name: wp.from_torch(t) for name, t in self._torch_buffers().items()}

    def _torch_buffers(self) -> dict[str, torch.Tensor]:
        named = {f"info_{k}": v for k, v in self.info.items()}
        named.update({f"obs_{k}": v for k, v in self.obs.items()})
        named.update(
            reward=self.reward,
            terminated=self.terminated,
            truncated=self.truncated,
            done=self.done,
            steps=self._steps,
            ret=self._return,
            grasped=self._grasped,
            lifted_aligned=self._lifted_aligned,
            stacked=self._stacked,
            episode_count=self._episode_count,
            jacobian=self._jacobian,
        )
        return named

    def _init_params(self) -> None:
        self.reward_params = reward_params(self.cfg)
        self.episode_params = episode_params(self.cfg)
        self.reset_params = reset_params(self.cfg, self.index)
        self.control_params = control_params(self.cfg, self.index, self.arm_step_limit)

    def _simulate(self) -> None:
        for _ in range(self.cfg.physics_substeps):
            self.solver.step(self.state, self.state, self.control, None, self.substep_dt)

    def _capture_physics(self) -> wp.Graph:
        self._simulate()  # loads every kernel module before capture; the reset that follows overwrites the state
        with wp.ScopedCapture(device=self.wp_device) as capture:
            self._simulate()
        return capture.graph

    # ----------------------------------------------------------------------------------------------------------
    # public API

    def reset(self) -> dict[str, torch.Tensor]:
        """Reset every world and return the first observations."""
        with wp.ScopedDevice(self.wp_device):
            self.done.fill_(True)
            self._reset_done_worlds()
            self.done.fill_(False)
            self._observe()
        self._needs_reset = False
        return self.obs

    def step(
        self, actions: torch.Tensor
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Advance every world by one policy step; see the module doc for what comes back."""
        self._check_actions(actions)
        if self._needs_reset:
            raise RuntimeError("call reset() before the first step()")
        with wp.ScopedDevice(self.wp_device):
            self._apply_actions(actions)
            if self._graph is not None:
                wp.capture_launch(self._graph)
            else:
                self._simulate()
            self._evaluate()
            self._gather(self._wp["info_final_state"])
            self._reset_done_worlds()
            self._observe()
        return self.obs, self.reward, self.terminated, self.truncated, self.info

    # ----------------------------------------------------------------------------------------------------------
    # step stages

    def _check_actions(self, actions: torch.Tensor) -> None:
        if not isinstance(actions, torch.Tensor):
            raise TypeError(f"actions must be a torch.Tensor, got {type(actions).__name__}")
        if actions.dtype != torch.float32:
            raise TypeError(f"actions must be float32, got {actions.dtype}")
        if tuple(actions.shape) != (self.num_envs, ACTION_DIM):
            raise ValueError(f"actions must have shape ({self.num_envs}, {ACTION_DIM}), got {tuple(actions.shape)}")
        if actions.device != self.device:
            raise ValueError(f"actions are on {actions.device}, the environment on {self.device}")
        if self.cfg.validate_actions and not bool(torch.isfinite(actions).all()):
            bad = (~torch.isfinite(actions)).any(dim=1).nonzero().flatten().tolist()
            raise ValueError(f"actions contain NaN or inf (envs {bad[:10]}{'...' if len(bad) > 10 else ''})")

    def _apply_actions(self, actions: torch.Tensor) -> None:
        wp.launch(
            actions_to_targets,
            dim=self.num_envs,
            inputs=[wp.from_torch(actions.contiguous()), self._wp["jacobian"], self.state.joint_q, self.control_params],
            outputs=[self.control.joint_target_q, self.control.joint_target_qd],
        )

    def _evaluate(self) -> None:
        idx, b = self.index, self._wp
        wp.launch(
            compute_reward,
            dim=self.num_envs,
            inputs=[
                self.state.body_q,
                idx.bodies_per_world,
                idx.white,
                idx.purple,
                idx.left_tip,
                idx.right_tip,
                idx.grip_site,
                self.reward_params,
            ],
            outputs=[b["info_r_dis"], b["info_r_lif"], b["info_r_ali"], b["info_r_sta"], b["reward"]],
        )
        wp.launch(
            update_episodes,
            dim=self.num_envs,
            inputs=[
                self.state.body_q,
                self.state.body_qd,
                b["reward"],
                idx.bodies_per_world,
                idx.white,
                idx.purple,
                idx.grip_site,
                self.reward_params,
                self.episode_params,
            ],
            outputs=[
                b["steps"],
                b["ret"],
                b["grasped"],
                b["lifted_aligned"],
                b["stacked"],
                b["info_physics_resets"],
                b["terminated"],
                b["truncated"],
                b["done"],
                b["info_episode_steps"],
                b["info_episode_return"],
                b["info_grasped"],
                b["info_lifted_aligned"],
                b["info_stacked"],
            ],
        )

    def _reset_done_worlds(self) -> None:
        b = self._wp
        wp.launch(
            reset_worlds,
            dim=self.num_envs,
            inputs=[b["done"], self._default_robot_q, self.reset_params],
            outputs=[
                b["episode_count"],
                self.state.joint_q,
                self.state.joint_qd,
                self.control.joint_target_q,
                self.control.joint_target_qd,
                b["steps"],
                b["ret"],
                b["grasped"],
                b["lifted_aligned"],
                b["stacked"],
            ],
        )
        wp.launch(
            mask_articulations,
            dim=self.model.articulation_count,
            inputs=[b["done"], self.articulations_per_world],
            outputs=[self._articulation_mask],
        )
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state, mask=self._articulation_mask)

    def _gather(self, state_out: wp.array) -> None:
        idx = self.index
        wp.launch(
            gather_observations,
            dim=self.num_envs,
            inputs=[
                self.state.body_q,
                self.state.joint_q,
                idx.bodies_per_world,
                idx.coords_per_world,
                idx.white,
                idx.purple,
                idx.grip_site,
                idx.camera,
                idx.finger_coords[0],
                idx.finger_coords[1],
            ],
            outputs=[state_out, self._camera_poses],
        )

    def _observe(self) -> None:
        position, _, jacobian = self.kinematics.pose_and_jacobian(self.joint_q[:, 0:6])
        self.obs["cpe"].copy_(position)
        self._jacobian.copy_(jacobian)
        self._gather(self._wp["obs_state"])
        self.camera.render(self.state, self._camera_poses, self._wp["obs_rgb"], self._wp.get("obs_depth"))

    @property
    def episode_step(self) -> torch.Tensor:
        """(N,) int32 policy steps taken so far in each world's current episode (0 right after a reset)."""
        return self._steps

    # ----------------------------------------------------------------------------------------------------------
    # checkpoints

    def _stateful_arrays(self) -> dict[str, wp.array]:
        """Every device array the next step reads: Newton state and targets, episode bookkeeping, observations and
        the solver's own data (warm starts included), by name."""
        arrays = {f"state.{k}": getattr(self.state, k) for k in ("joint_q", "joint_qd", "body_q", "body_qd")}
        arrays.update({f"control.{k}": getattr(self.control, k) for k in ("joint_target_q", "joint_target_qd")})
        arrays.update({f"env.{k}": v for k, v in self._wp.items()})

        def collect(prefix: str, obj: object, depth: int = 0) -> None:
            for key, value in vars(obj).items():
                if isinstance(value, wp.array):
                    arrays[f"{prefix}.{key}"] = value
                elif depth < 2 and hasattr(value, "__dict__") and type(value).__module__.startswith("mujoco_warp"):
                    collect(f"{prefix}.{key}", value, depth + 1)

        collect("solver", self.solver.mjw_data)
        return arrays

    def state_dict(self) -> dict[str, np.ndarray]:
        """Host copies of everything the next step depends on: loading it into an env of the same config continues
        the run exactly (same observations, rewards and resets). For checkpoints, not for the step loop."""
        return {name: array.numpy().copy() for name, array in self._stateful_arrays().items()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """Restore :meth:`state_dict` output and return the observation it holds (as :meth:`reset` would)."""
        arrays = self._stateful_arrays()
        missing = sorted(set(arrays) - set(state))
        if missing:
            raise ValueError(f"environment state lacks {missing[:5]}{'...' if len(missing) > 5 else ''}")
        for name, array in arrays.items():
            if tuple(state[name].shape) != tuple(array.numpy().shape):
                raise ValueError(
                    f"environment state {name} has shape {state[name].shape}, this env {array.numpy().shape}: "
                    "was it saved with another num_envs or image_size?"
                )
            array.assign(state[name])
        self._needs_reset = False
        return self.obs
