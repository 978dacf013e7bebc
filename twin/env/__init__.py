"""The twin as a reinforcement-learning environment: :class:`TeleopEnv` (dm_env) and
:class:`GymTeleopEnv`, its Gymnasium adapter (imported on first use, so that TeleopEnv
needs no Gymnasium); docs/env.md."""

from .teleop_env import TeleopEnv

__all__ = ["GymTeleopEnv", "TeleopEnv"]


def __getattr__(name: str):
    if name == "GymTeleopEnv":
        from .gym_env import GymTeleopEnv

        return GymTeleopEnv
    raise AttributeError(f"module 'twin.env' has no attribute {name!r}")
