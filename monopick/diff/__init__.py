"""The differentiable-physics kit: Warp kernels under ``wp.Tape`` as torch functions (soft camera, cube physics, the
reward) and the gradient demos built on them (``monopick grad-demo``)."""
