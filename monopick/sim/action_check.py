"""Checks of the actions handed to ``PickPlaceEnv.step``, without a host sync on the hot path.

Type, dtype, shape and device are host metadata and are checked at once. NaN and inf need the values:

- on the CPU they are checked before simulating (reading a CPU tensor costs no sync);
- on a GPU, reading them every step would stall the queue until the GPU caught up. Instead the control kernel
  counts, per world, the steps whose actions held a non-finite entry (it applies those entries as 0: the arm holds
  still) in ``info["nonfinite_actions"]``; the check copies those counts to pinned host memory behind the step's
  work and reads the copy at a later step, once its CUDA event says it has landed (``Event.query``, which never
  waits). An error is raised a few steps after the bad actions, before simulating the current ones, naming the
  worlds.
"""

from __future__ import annotations

import torch


class ActionCheck:
    """Raise ``TypeError`` / ``ValueError`` for actions the env cannot take.

    Args:
        num_envs: N.
        action_dim: A.
        device: the env's torch device.
        validate_values: whether NaN / inf raise (module doc); the counts are kept either way.
        nonfinite_counts: int32 (N,) on ``device``, the control kernel's per-world counts of non-finite actions.
        deferred: read the counts behind the steps instead of checking the values first (default: on a GPU).
    """

    def __init__(
        self,
        num_envs: int,
        action_dim: int,
        device: torch.device,
        validate_values: bool,
        nonfinite_counts: torch.Tensor,
        deferred: bool | None = None,
    ) -> None:
        self.shape = (num_envs, action_dim)
        self.device = device
        self.validate_values = validate_values
        self.counts = nonfinite_counts
        cuda = device.type == "cuda"
        self._deferred = validate_values and (cuda if deferred is None else deferred)
        if self._deferred:
            self._host = torch.zeros(num_envs, dtype=torch.int32, pin_memory=cuda)
            self._reported = torch.zeros(num_envs, dtype=torch.int32)
            self._landed = torch.cuda.Event() if cuda else None  # on the CPU a copy has landed when it returns
            self._in_flight = False

    def __call__(self, actions: torch.Tensor) -> None:
        """Check ``actions`` before they are simulated."""
        if not isinstance(actions, torch.Tensor):
            raise TypeError(f"actions must be a torch.Tensor, got {type(actions).__name__}")
        if actions.dtype != torch.float32:
            raise TypeError(f"actions must be float32, got {actions.dtype}")
        if tuple(actions.shape) != self.shape:
            raise ValueError(f"actions must have shape {self.shape}, got {tuple(actions.shape)}")
        if actions.device != self.device:
            raise ValueError(f"actions are on {actions.device}, the environment on {self.device}")
        if not self.validate_values:
            return
        if self._deferred:
            self._check_landed_counts()
        elif not bool(torch.isfinite(actions).all()):
            self._raise((~torch.isfinite(actions)).any(dim=1).nonzero().flatten().tolist(), "")

    def after_step(self) -> None:
        """Start copying the counts behind the step just enqueued (GPU only; a copy still in flight is left be)."""
        if self._deferred and not self._in_flight:
            self._host.copy_(self.counts, non_blocking=True)
            if self._landed is not None:
                self._landed.record()
            self._in_flight = True

    def restart_from_counts(self) -> None:
        """Take the current counts as already reported (after the env's state was loaded: the counts are counted
        over each world's life, so a resumed run would otherwise report its predecessor's faults again)."""
        if self._deferred:
            self._reported.copy_(self.counts.cpu())
            self._in_flight = False

    def _check_landed_counts(self) -> None:
        if not (self._in_flight and (self._landed is None or self._landed.query())):
            return
        self._in_flight = False
        new = self._host > self._reported
        if bool(new.any()):
            self._reported.copy_(self._host)
            self._raise(new.nonzero().flatten().tolist(), " in a recent step (found without stalling the GPU)")

    @staticmethod
    def _raise(envs: list[int], when: str) -> None:
        shown = f"{envs[:10]}{'...' if len(envs) > 10 else ''}"
        raise ValueError(
            f"actions contain NaN or inf{when} (envs {shown}); such entries are applied as 0 (the arm holds still). "
            "EnvConfig(validate_actions=False) counts them in info['nonfinite_actions'] instead of raising"
        )
