"""The paper's reward (Algorithm 3) as a torch function of the points it reads, differentiable through the env's own
Warp function (:func:`monopick.kernels.reward.algorithm3`).

    reward, terms = algorithm3_reward(points, EnvConfig())   # points (N, 5, 3): a, b, c, d, e; reward (N,)
    reward.sum().backward()                                   # points.grad

The gradient is the derivative of each branch where it is taken: ``r_ali`` and ``r_sta`` switch on and off (at
``lifted = 0.5`` and at the stack tolerances) and ``clip`` and ``max`` have kinks, so on those sets the reward jumps
or bends and the gradient is one-sided; elsewhere it is exact. ``r_sta`` is ``clip(D_ae, 0, 1)`` inside the stack
pose, so it pulls the grip site away from the cube there.
"""

from __future__ import annotations

import torch
import warp as wp

from ..kernels.reward import RewardTerms, reward_of_points
from ..sim.config import EnvConfig
from ..sim.kernel_params import reward_params
from .bridge import TapedOp, apply

TERM_NAMES = ("r_dis", "r_lif", "r_ali", "r_sta")


class _Reward(TapedOp):
    name = "algorithm3_reward"
    inputs = {"points": wp.vec3}
    differentiable = frozenset(inputs)

    def __init__(self, cfg: EnvConfig) -> None:
        self.params = reward_params(cfg)

    def outputs(self, inputs):
        n = inputs["points"].shape[0]
        return {name: (torch.empty(n, device=inputs["points"].device), wp.float32) for name in ("reward", *TERM_NAMES)}

    def record(self, views, outputs):
        terms = RewardTerms()
        for name, array in outputs.items():
            setattr(terms, name, array)
        # the env's grasp test needs the fingers, which these points lack: a placeholder the kernel leaves alone
        n = views["points"].shape[0]
        terms.grasping = wp.zeros(n, dtype=wp.bool, device=views["points"].device)
        wp.launch(reward_of_points, dim=views["points"].shape[0], inputs=[views["points"], self.params],
                  outputs=[terms])  # fmt: skip


def algorithm3_reward(
    points: torch.Tensor, cfg: EnvConfig | None = None
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The reward (N,) and its terms (each (N,)) of :mod:`monopick.kernels.reward` for ``points`` (N, 5, 3) [m]:
    white-cube centre, purple-cube centre, the two finger tips and the grip site, in the env's world frame.
    ``cfg`` gives the gains, weights, sizes and table height (default :class:`EnvConfig`)."""
    if points.ndim != 3 or tuple(points.shape[1:]) != (5, 3):
        raise ValueError(f"points must have shape (N, 5, 3) (a, b, c, d, e per world), got {tuple(points.shape)}")
    cfg = cfg or EnvConfig()
    reward, *terms = apply(_Reward(cfg), points=points.to(torch.float32).contiguous())
    return reward, dict(zip(TERM_NAMES, terms, strict=True))
