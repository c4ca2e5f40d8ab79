"""monopick: GPU-batched pick-and-stack from an eye-in-hand RGB camera on Newton and Warp.

``PickPlaceEnv`` and ``EnvConfig`` load the simulator on first use, so pure-torch parts (``monopick.rl``) import
without it.
"""

__all__ = ["EnvConfig", "PickPlaceEnv"]


def __getattr__(name: str):
    if name == "EnvConfig":
        from .sim.config import EnvConfig

        return EnvConfig
    if name == "PickPlaceEnv":
        from .sim.env import PickPlaceEnv

        return PickPlaceEnv
    raise AttributeError(f"module 'monopick' has no attribute {name!r}")
