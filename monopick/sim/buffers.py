"""The environment's tensors: what a step returns and what persists between steps, owned by torch on the env's
device, and the Warp structs through which the kernels write them in place (zero-copy views, built once).

Shapes (N worlds, H = W image side, K = :data:`STATE_DIM`); each tensor is rewritten by every step:

=================== ======================= ==================================================================
obs["rgb"]          uint8 (N, 3, H, W)      eye-in-hand camera (absent with ``renderer="none"``)
obs["cpe"]          float32 (N, 3)          grip-site position, pytorch-kinematics FK [m]
obs["state"]        float32 (N, K)          privileged state (:mod:`monopick.kernels.observe`)
obs["first"]        bool (N,)               this observation is the first of an episode (dm_env's FIRST)
obs["depth"]        float32 (N, H, W)       only with ``EnvConfig(depth=True)``
reward              float32 (N,)
terminated          bool (N,)               success (stacked)
truncated           bool (N,)               time limit or blown-up physics
info[...]           (N,) each               :data:`INFO_KEYS`; ``final_state`` is (N, K)
=================== ======================= ==================================================================
"""

from __future__ import annotations

import torch
import warp as wp

from ..kernels.episode import EpisodeCounters, StepReport
from ..kernels.observe import STATE_DIM
from ..kernels.reward import RewardTerms

INFO_KEYS = (
    "held",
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
    "nonfinite_actions",
    "solver_overflow",
    "grasping",
    "start_grasped",
    "start_stacked",
    "final_state",
)
"""``info`` entries: ``held`` (this step: the white cube off the table in the grip, the one test that the phase
flags and evaluation's failure causes use, :mod:`monopick.kernels.episode`), the episode's phase flags, this step's
reward terms, the episode's steps and return, faults counted over the env's life per world (blown-up physics, steps
whose actions held NaN or inf, and the bitmask of MuJoCo-Warp's overflows, ``mujoco_warp.OverflowType``: contact or
constraint buffers full, solver or line-search iteration limits reached ...), ``grasping`` (this step: the fingers
closed on the white cube, lifted or not; the privileged state's entry :data:`~monopick.kernels.observe.STATE_SLICES`
``"grasping"``), ``start_grasped`` (the episode began with the cube in the gripper, ``EnvConfig.grasped_starts`` or
``stack_starts``), ``start_stacked`` (... at the stack pose, ``EnvConfig.stack_starts``) and
the privileged state after the step's physics (for a world that finished, its last state)."""
PHASE_FLAGS = ("grasped", "lifted_aligned", "stacked")
"""The episode's phase flags (``info`` entries, bool (N,)), in the order of the paper's Table 1."""
_TERMS = ("r_dis", "r_lif", "r_ali", "r_sta")


class EnvBuffers:
    """Every tensor of the env (module doc) and the Warp structs over them.

    Attributes:
        obs, reward, terminated, truncated, info: what ``step`` returns.
        done: bool (N,), ``terminated | truncated``: the worlds the reset kernel resets.
        counters: the persistent episode bookkeeping, torch side of :attr:`episode_counters`.
        jacobian: float32 (N, 6, 6), the grip-site Jacobian at the observed joint positions (the next IK's).
        views: a Warp array over each tensor, by the names of :meth:`tensors`.
        reward_terms, report, episode_counters: the kernels' structs of those views.
    """

    def __init__(self, num_envs: int, image_size: int, depth: bool, device: torch.device, camera: bool = True) -> None:
        n, s = num_envs, image_size

        def zeros(*shape: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.zeros(*shape, dtype=dtype, device=device)

        flag, count = torch.bool, torch.int32
        self.obs = {"rgb": zeros(n, 3, s, s, dtype=torch.uint8)} if camera else {}
        self.obs.update(cpe=zeros(n, 3), state=zeros(n, STATE_DIM))
        self.obs["first"] = zeros(n, dtype=flag)
        if depth:
            self.obs["depth"] = zeros(n, s, s)
        self.reward = zeros(n)
        self.terminated, self.truncated, self.done = zeros(n, dtype=flag), zeros(n, dtype=flag), zeros(n, dtype=flag)
        self.info = {k: zeros(n, dtype=flag) for k in ("held", *PHASE_FLAGS)}
        self.info.update({k: zeros(n) for k in _TERMS})
        self.info.update(episode_steps=zeros(n, dtype=count), episode_return=zeros(n))
        self.info.update(physics_resets=zeros(n, dtype=count), nonfinite_actions=zeros(n, dtype=count))
        self.info.update(grasping=zeros(n, dtype=flag), start_grasped=zeros(n, dtype=flag))
        self.info["start_stacked"] = zeros(n, dtype=flag)
        self.info["final_state"] = zeros(n, STATE_DIM)
        self.counters = {k: zeros(n, dtype=flag) for k in (*PHASE_FLAGS, "start_grasped", "start_stacked")}
        self.counters.update(steps=zeros(n, dtype=count), return_sum=zeros(n), episode_count=zeros(n, dtype=count))
        self.counters["settled_steps"] = zeros(n, dtype=count)
        self.jacobian = zeros(n, 6, 6)

        self.views = {name: wp.from_torch(tensor) for name, tensor in self.tensors().items()}
        terms = {k: f"info.{k}" for k in (*_TERMS, "grasping")}
        self.reward_terms = self._struct(RewardTerms(), reward="reward", **terms)
        report = {
            k: f"info.{k}"
            for k in (
                "episode_steps",
                "episode_return",
                "held",
                *PHASE_FLAGS,
                "start_grasped",
                "start_stacked",
                "final_state",
            )
        }
        self.report = self._struct(StepReport(), terminated="terminated", truncated="truncated", done="done", **report)
        counters = {k: f"counters.{k}" for k in self.counters}
        self.episode_counters = self._struct(EpisodeCounters(), physics_resets="info.physics_resets", **counters)

    def _struct(self, struct, **fields: str):
        """``struct`` with each field set to the view named by ``fields``."""
        for field, name in fields.items():
            setattr(struct, field, self.views[name])
        return struct

    def tensors(self) -> dict[str, torch.Tensor]:
        """Every tensor above by a unique name (``obs.rgb``, ``info.grasped``, ``counters.steps`` ...)."""
        named = {f"obs.{k}": v for k, v in self.obs.items()}
        named.update({f"info.{k}": v for k, v in self.info.items()})
        named.update({f"counters.{k}": v for k, v in self.counters.items()})
        named.update(reward=self.reward, terminated=self.terminated, truncated=self.truncated, done=self.done)
        named["jacobian"] = self.jacobian
        return named
