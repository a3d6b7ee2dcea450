"""``mujoco``, imported after choosing its GL backend: the one place that decides ``MUJOCO_GL``.

MuJoCo reads ``MUJOCO_GL`` when it is first imported; on Linux chac defaults it to ``egl``, which
renders without a display (a value the user set wins). Every chac env module imports ``mujoco``
from here.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

__all__ = ["mujoco"]
