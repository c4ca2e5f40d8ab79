"""monopick: GPU-batched pick-and-stack from an eye-in-hand RGB camera on Newton and Warp."""

from .config import EnvConfig
from .env import PickPlaceEnv

__all__ = ["EnvConfig", "PickPlaceEnv"]
