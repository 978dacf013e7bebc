"""Teleoperation over a network: the channel between master and slave (delay, jitter, loss,
send period) and the bilateral architectures at its ports (direct, wave, tdpa);
docs/network.md."""

from .channel import Link, Schedule, loss_pattern, schedule
from .config import NetworkConfig, from_params

__all__ = ["Link", "NetworkConfig", "Schedule", "from_params", "loss_pattern", "schedule"]
