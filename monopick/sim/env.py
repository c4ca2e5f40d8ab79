"""The batched pick-and-stack environment.

Contract (N = ``num_envs``, H = W = ``image_size + 2 * image_margin``, K = :data:`STATE_DIM`; every tensor lives on
``env.device``)::

    obs = env.reset()
    obs["rgb"]    uint8   (N, 3, H, W)  eye-in-hand camera (absent with ``renderer="none"``: no render at all)
    obs["cpe"]    float32 (N, 3)        grip-site position in the robot-base frame [m] (pytorch-kinematics FK)
    obs["state"]  float32 (N, K)        privileged state, layout in :mod:`monopick.kernels.observe`
    obs["first"]  bool    (N,)          this observation begins an episode (all after reset(); dm_env's FIRST)
    obs["depth"]  float32 (N, H, W)     only with ``EnvConfig(depth=True)``: inspection, never a policy input
    obs, reward, terminated, truncated, info = env.step(actions)   # actions float32 (N, 7) in [-1, 1]

Actions: ``actions[:, :3]`` move the grip site by ``action_scale[:3]`` metres per step along the base axes,
``actions[:, 3:6]`` turn it by ``action_scale[3:]`` radians about them (axis-angle), ``actions[:, 6] >= 0`` opens the
gripper and ``< 0`` closes it. Values outside [-1, 1] are clipped. Damped-least-squares IK on pytorch-kinematics
Jacobians (:mod:`monopick.kernels.control`) turns the pose change into arm joint position and velocity targets
(each joint's step capped by its velocity limit), which MuJoCo-Warp's drives follow for ``physics_substeps`` steps.
NaN / inf actions raise (:mod:`monopick.sim.action_check`: at once on the CPU, a few steps later on a GPU).

Automatic resets (``EnvConfig.autoreset``, the default): a world whose episode ends (``terminated``: stacked;
``truncated``: time limit or blown-up physics) is reset inside :meth:`PickPlaceEnv.step`. For such a world the
returned ``obs`` is the first observation of its next episode (``obs["first"]`` is set), while ``reward``,
``terminated``, ``truncated`` and every ``info`` entry describe the step that ended the old one
(``info["episode_steps"]``, ``info["episode_return"]``, the phase flags and ``info["final_state"]`` are the finished
episode's). With ``autoreset=False`` nothing is reset inside ``step``: the
returned ``obs`` is the finished episode's last, and the caller resets those worlds with ``reset(mask=...)``.

Two sources of the grip-site position, on purpose: ``obs["cpe"]`` is pytorch-kinematics FK of the arm's joint
angles, what a real robot computes from its encoders (the paper's CPE, and the Jacobian the IK needs comes with it);
the reward, the phase flags and ``obs["state"]`` read Newton's body poses, which also hold the finger tips and the
cubes. The two agree to micrometres (``tests/test_scene.py``, ``tests/test_env.py``).

The returned tensors are the environment's own buffers (:mod:`monopick.sim.buffers`), rewritten by the next call: clone
what you keep.
"""

from __future__ import annotations

import warnings

import newton
import torch
import warp as wp

from ..kernels.control import actions_to_targets
from ..kernels.episode import update_episodes
from ..kernels.observe import STATE_DIM, gather_observations
from ..kernels.reset import mask_articulations, place_in_gripper, reset_worlds
from ..kernels.reward import compute_reward
from ..render.appearance import Appearance
from ..render.camera import make_camera
from ..render.perturbations import PERTURBATIONS, parse_aspects
from .action_check import ActionCheck
from .buffers import INFO_KEYS, EnvBuffers
from .config import EnvConfig
from .kernel_params import control_params, episode_params, reset_params, reward_params
from .kinematics import GripKinematics
from .physics import make_physics
from .scene import build_scene, default_joint_q
from .stack_starts import stack_start_arm_poses
from .warp_stream import on_torch_stream

ACTION_DIM = 7
__all__ = ["ACTION_DIM", "INFO_KEYS", "PickPlaceEnv", "STATE_DIM"]


class PickPlaceEnv:
    """N UR10 + Franka-hand worlds picking the white cube and stacking it on the purple one (see module doc).

    A step runs, in order: the action check, the IK (:mod:`~monopick.kernels.control`, at the Jacobian of the
    observation the actions answer), the physics substeps, the reward (:mod:`~monopick.kernels.reward`), the episode
    bookkeeping (:mod:`~monopick.kernels.episode`), the resets of finished worlds (:mod:`~monopick.kernels.reset`),
    and the observation: pytorch-kinematics FK and Jacobian, the state and camera poses
    (:mod:`~monopick.kernels.observe`) and the render.
    """

    action_dim = ACTION_DIM
    state_dim = STATE_DIM

    def __init__(self, cfg: EnvConfig | None = None) -> None:
        cfg = cfg or EnvConfig()
        cfg.validate()
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.image_size = cfg.image_size
        """Side of the image a network reads [px]."""
        self.image_margin = cfg.image_margin
        self.render_size = cfg.render_size
        """Side of ``obs["rgb"]`` [px]: ``image_size`` and its margin (``EnvConfig.image_margin``)."""
        self.wp_device = wp.get_device(cfg.resolved_device())
        self.device = torch.device(wp.device_to_torch(self.wp_device))

        with on_torch_stream(self.wp_device):
            self.model, self.index = build_scene(cfg.num_envs, cfg.scene, device=self.wp_device)
            self.layout = self.index.layout()
            self.physics = make_physics(
                cfg.physics_backend, self.model, cfg.policy_dt, cfg.physics_substeps, threads=cfg.physics_threads,
                iterations=cfg.solver_iterations, ls_iterations=cfg.solver_ls_iterations,
                integrator=cfg.solver_integrator, cone=cfg.solver_cone,
            )  # fmt: skip
            self.state, self.control = self.physics.state, self.physics.control
            camera = cfg.renderer != "none"
            self.buffers = EnvBuffers(cfg.num_envs, cfg.render_size, cfg.depth, self.device, camera=camera)
            self.obs, self.info = self.buffers.obs, self.buffers.info
            # MuJoCo-Warp ORs each world's overflows into its own array: info reads it without a copy
            self.info["solver_overflow"] = wp.to_torch(self.physics.overflow)
            n, idx = cfg.num_envs, self.index
            # Zero-copy torch views of Newton's flat joint arrays, one row per world.
            self.joint_q = wp.to_torch(self.state.joint_q).view(n, idx.coords_per_world)
            self.joint_qd = wp.to_torch(self.state.joint_qd).view(n, idx.dofs_per_world)
            arm = list(idx.arm_dofs)
            arm_step_limit = self.model.joint_velocity_limit.numpy()[arm] * cfg.policy_dt
            self.action_scale = torch.tensor(cfg.action_scale, device=self.device)
            self.control_params = control_params(cfg, arm_step_limit)
            self.reward_params = reward_params(cfg)
            self.episode_params = episode_params(cfg)
            self.reset_params = reset_params(cfg)
            self.check_actions = ActionCheck(
                n, ACTION_DIM, self.device, cfg.validate_actions, self.info["nonfinite_actions"]
            )
            self.kinematics = GripKinematics(self.device)
            self.camera = None
            if camera:
                self.camera = make_camera(
                    cfg.renderer,
                    self.model,
                    cfg.render_size,
                    cfg.render_size,
                    cfg.render_fov_deg,
                    cfg.depth,
                    cfg.shadows,
                )
            self._camera_poses = wp.zeros(n, dtype=wp.transform)
            self.appearance = None
            if cfg.appearance != "none":
                spec = PERTURBATIONS[cfg.appearance]
                self.appearance = Appearance(
                    self.camera.camera, spec, n, cfg.seed, self.device, strength=cfg.appearance_strength,
                    share=cfg.appearance_share, scaled=parse_aspects(cfg.appearance_scaled),
                )  # fmt: skip
            self._articulations_per_world = self.model.articulation_count // n
            self._articulation_mask = wp.zeros(self.model.articulation_count, dtype=wp.bool)
            self._default_robot_q = wp.array(default_joint_q(cfg.scene), dtype=float)
            stack_arm_q = torch.zeros(1, 6)  # read only by stack starts
            if cfg.stack_starts > 0.0:
                stack_arm_q = stack_start_arm_poses(cfg)
            self._stack_arm_q = wp.array(stack_arm_q.numpy(), dtype=float)
        self._needs_reset = True

    # ----------------------------------------------------------------------------------------------------------
    # public API

    def reset(self, seed: int | None = None, mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Reset worlds and return the observation of all of them.

        Args:
            seed: draw the scenes from this seed from now on: a reset of every world with ``seed=s`` draws what a
                new env built with ``EnvConfig(seed=s)`` draws (default: keep the current stream).
            mask: bool (N,) on the env's device, the worlds to reset (default: all); the others keep their episode
                (their observation is returned as it is, with ``obs["first"]`` unset).
        """
        b = self.buffers
        if mask is not None and (mask.dtype != torch.bool or tuple(mask.shape) != (self.num_envs,)):
            raise ValueError(
                f"mask must be a bool tensor of shape ({self.num_envs},), got {mask.dtype} {tuple(mask.shape)}"
            )
        if self._needs_reset and mask is not None and not bool(mask.all()):
            raise RuntimeError("the first reset() must reset every world (pass no mask)")
        with on_torch_stream(self.wp_device):
            if seed is not None:
                self.reset_params.seed = int(seed)
                b.counters["episode_count"].zero_()
                if self.appearance is not None:
                    self.appearance.reseed(seed)
            b.done.copy_(mask) if mask is not None else b.done.fill_(True)
            self._reset_done_worlds()
            b.done.fill_(False)
            self._observe()
        self._needs_reset = False
        return self.obs

    def step(
        self, actions: torch.Tensor
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Advance every world by one policy step; see the module doc for what comes back."""
        self.check_actions(actions)
        if self._needs_reset:
            raise RuntimeError("call reset() before the first step()")
        b = self.buffers
        with on_torch_stream(self.wp_device):
            self._apply_actions(actions)
            self.check_actions.after_step()
            self.physics.step()
            self._evaluate()
            if self.cfg.autoreset:
                self._reset_done_worlds()
            else:
                self.obs["first"].fill_(False)
            self._observe()
        return self.obs, b.reward, b.terminated, b.truncated, self.info

    def forward(self) -> dict[str, torch.Tensor]:
        """Recompute the body poses and every observation from the joint coordinates in ``env.state`` (as MuJoCo's
        ``mj_forward``), after code edited them between steps; returns the observation. The next step's IK then
        linearises at the edited pose."""
        with on_torch_stream(self.wp_device):
            newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state)
            self._observe()
        return self.obs

    @property
    def episode_step(self) -> torch.Tensor:
        """(N,) int32 policy steps taken so far in each world's current episode (0 right after a reset)."""
        return self.buffers.counters["steps"]

    @property
    def jacobian(self) -> torch.Tensor:
        """(N, 6, 6) grip-site Jacobian at the observed joint positions (rows: linear then angular velocity, base
        frame), computed with ``obs["cpe"]``; the next step's IK reads it."""
        return self.buffers.jacobian

    # ----------------------------------------------------------------------------------------------------------
    # step stages

    def _apply_actions(self, actions: torch.Tensor) -> None:
        wp.launch(
            actions_to_targets,
            dim=self.num_envs,
            inputs=[
                wp.from_torch(actions.contiguous()),
                self.buffers.views["jacobian"],
                self.state.joint_q,
                self.control_params,
                self.layout,
            ],
            outputs=[
                self.buffers.views["info.nonfinite_actions"],
                self.control.joint_target_q,
                self.control.joint_target_qd,
            ],
        )

    def _evaluate(self) -> None:
        b = self.buffers
        wp.launch(
            compute_reward,
            dim=self.num_envs,
            inputs=[self.state.body_q, self.state.body_qd, self.state.joint_q, self.layout, self.reward_params],
            outputs=[b.reward_terms],
        )
        wp.launch(
            update_episodes,
            dim=self.num_envs,
            inputs=[
                self.state.body_q,
                self.state.body_qd,
                self.state.joint_q,
                self.layout,
                b.reward_terms.grasping,
                self.reward_params,
                self.episode_params,
            ],
            outputs=[b.reward_terms.reward, b.episode_counters, b.report],
        )

    def _reset_done_worlds(self) -> None:
        b = self.buffers
        wp.launch(
            reset_worlds,
            dim=self.num_envs,
            inputs=[b.report.done, self._default_robot_q, self._stack_arm_q, self.reset_params, self.layout],
            outputs=[
                b.episode_counters,
                b.views["obs.first"],
                self.state.joint_q,
                self.state.joint_qd,
                self.control.joint_target_q,
                self.control.joint_target_qd,
            ],
        )
        wp.launch(
            mask_articulations,
            dim=self.model.articulation_count,
            inputs=[b.report.done, self._articulations_per_world],
            outputs=[self._articulation_mask],
        )
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state, mask=self._articulation_mask)
        if self.cfg.grasped_starts + self.cfg.stack_starts > 0.0:
            wp.launch(
                place_in_gripper,
                dim=self.num_envs,
                inputs=[b.report.done, self.reset_params, self.layout, b.episode_counters],
                outputs=[self.state.joint_q, self.state.body_q, self.state.body_qd],
            )
        if self.appearance is not None:
            self.appearance.draw(self.buffers.done)

    def _observe(self) -> None:
        self._kinematics()
        self._gather()
        self._render()

    def _kinematics(self) -> None:
        """pytorch-kinematics FK and Jacobian of the grip site at the current arm joints (the CPE and the IK's)."""
        arm = self.joint_q[:, self.index.arm_dofs[0] : self.index.arm_dofs[-1] + 1]
        position, _, jacobian = self.kinematics.pose_and_jacobian(arm)
        self.obs["cpe"].copy_(position)
        self.buffers.jacobian.copy_(jacobian)

    def _gather(self) -> None:
        wp.launch(
            gather_observations,
            dim=self.num_envs,
            inputs=[self.state.body_q, self.state.joint_q, self.layout, self.reward_params],
            outputs=[self.buffers.views["obs.state"], self._camera_poses],
        )

    def _render(self) -> None:
        if self.camera is None:
            return
        views = self.buffers.views
        if self.appearance is None:
            self.camera.render(self.state, self._camera_poses, views["obs.rgb"], views.get("obs.depth"))
            return
        self.appearance.next_frame()
        look = self.appearance.look
        self.camera.render(self.state, self._camera_poses, views["obs.rgb"], views.get("obs.depth"), look=look)

    def set_appearance_strength(self, strength: float) -> None:
        """Scale the appearance's draws from the next episode starts on: ``strength`` in [0, 1] of each aspect's
        departure from the plain scene (0 renders it plain, 1 ``EnvConfig.appearance``'s ranges, the default); a
        widening schedule sets it (``DaggerConfig.teacher_widen_at``)."""
        if self.appearance is None:
            raise ValueError("EnvConfig.appearance is 'none': there is no appearance to scale")
        if not 0.0 <= strength <= 1.0:
            raise ValueError(f"appearance strength must be in [0, 1], got {strength}")
        self.appearance.strength = float(strength)

    # ----------------------------------------------------------------------------------------------------------
    # checkpoints

    def _stateful_arrays(self) -> dict[str, wp.array]:
        """Every device array the next step reads (physics, drive targets, solver data, the env's buffers)."""
        arrays = self.physics.arrays()
        arrays.update({f"env.{k}": v for k, v in self.buffers.views.items()})
        return arrays

    def state_dict(self) -> dict[str, torch.Tensor]:
        """CPU copies of everything the next step depends on: loading it into an env of the same config continues
        the run exactly (same observations, images, rewards and resets). The device arrays by name, the scenes'
        seed (``env.reset_seed``, moved by ``reset(seed=...)``) and, with an appearance, its draws, generator and
        noise seed (``appearance.*``). For checkpoints, not for the step loop."""
        state = {name: wp.to_torch(array).cpu().clone() for name, array in self._stateful_arrays().items()}
        state["env.reset_seed"] = torch.tensor(int(self.reset_params.seed), dtype=torch.int64)
        if self.appearance is not None:
            state.update({f"appearance.{k}": v for k, v in self.appearance.state_dict().items()})
        return state

    def _load_appearance(self, state: dict[str, torch.Tensor]) -> None:
        if state:
            self.appearance.load_state_dict(state)
            return
        warnings.warn(
            "the environment state holds no appearance draws (saved before they were): every world keeps this env's "
            "first draws from the config's seed, so the images differ from those of the run that saved it",
            stacklevel=3,
        )

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Restore :meth:`state_dict` output and return the observation it holds (as :meth:`reset` would). A state
        saved before ``env.reset_seed`` and ``appearance.*`` were still loads: the scenes then follow the config's
        seed, and the appearance keeps this env's first draws (a warning says its images differ from the saver's)."""
        arrays = self._stateful_arrays()
        missing = sorted(set(arrays) - set(state))
        if missing:
            raise ValueError(f"environment state lacks {missing[:5]}{'...' if len(missing) > 5 else ''}")
        for name, array in arrays.items():
            target = wp.to_torch(array)
            if tuple(state[name].shape) != tuple(target.shape):
                raise ValueError(
                    f"environment state {name} has shape {tuple(state[name].shape)}, this env {tuple(target.shape)}:"
                    " was it saved with another num_envs or image_size?"
                )
            target.copy_(torch.as_tensor(state[name]))
        if "env.reset_seed" in state:  # else the config's seed: right unless the saver called reset(seed=...)
            self.reset_params.seed = int(state["env.reset_seed"])
        if self.appearance is not None:
            self._load_appearance({k[len("appearance.") :]: v for k, v in state.items() if k.startswith("appearance.")})
        self.check_actions.restart_from_counts()
        self._needs_reset = False
        return self.obs
