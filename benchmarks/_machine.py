"""What a benchmark ran on, printed with its figures (shared by the DDS benchmarks)."""

from __future__ import annotations

import os
import platform
from importlib.metadata import version

import numpy as np


def describe_run(env: dict[str, str], where: str) -> str:
    """Machine, versions, DDS configuration and load: the context a figure needs."""
    return (
        f"{platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs), Python {platform.python_version()}, "
        f"numpy {np.__version__}, cyclonedds {version('cyclonedds')}, DDS {where}, domain {env['ROS_DOMAIN_ID']}, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
