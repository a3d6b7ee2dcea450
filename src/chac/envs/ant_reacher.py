"""AntReacher: the ant walks to a goal anywhere in a square arena (HAC's Ant reacher).

The arena is closed by four walls centred at +-12 (half-thickness 0.25, so their inner faces are
at +-11.75, the subgoal bounds), 2 m high. Motors have gear 16. Start and goal torso xy are
uniform in +-9.5 (HAC's uniform goals, not the four-rooms sampler of the original CHAC code); the
goal height is uniform in [0.45, 0.55]; the start is redrawn until its xy lies more than 8 from
the goal's. Thresholds: end goal (0.5, 0.5, 0.2), subgoal (0.5, 0.5, 0.2, 0.5, 0.5).
"""

from __future__ import annotations

import numpy as np

from chac.envs.ant import AntEnv, ant_model_xml
from chac.envs.mujoco_base import CameraView

GEAR = 16.0
"""Gear of every motor."""
WALL_CENTRE = 12.0
"""The four walls are centred at +-WALL_CENTRE."""
WALL_HALF_THICKNESS = 0.25
"""Half-thickness of each wall: the inner faces lie at +-11.75."""
WALL_HALF_HEIGHT = 1.0
"""Walls are 2 m high."""
SAMPLE_HALF = 9.5
"""Start and goal torso xy are uniform in +-SAMPLE_HALF."""
MIN_START_GOAL_DISTANCE = 8.0
"""The start's xy is redrawn until it lies more than this far from the goal's."""


def arena_walls() -> list[tuple[str, tuple, tuple]]:
    length = WALL_CENTRE + WALL_HALF_THICKNESS  # long enough to close the corners
    z = WALL_HALF_HEIGHT
    return [
        ("wall_east", (WALL_CENTRE, 0.0, z), (WALL_HALF_THICKNESS, length, z)),
        ("wall_west", (-WALL_CENTRE, 0.0, z), (WALL_HALF_THICKNESS, length, z)),
        ("wall_north", (0.0, WALL_CENTRE, z), (length, WALL_HALF_THICKNESS, z)),
        ("wall_south", (0.0, -WALL_CENTRE, z), (length, WALL_HALF_THICKNESS, z)),
    ]


class AntReacherEnv(AntEnv):
    """The ant in an open square arena; goals anywhere in +-9.5."""

    def __init__(self, render_mode: str | None = None):
        xml = ant_model_xml("ant_reacher", GEAR, arena_walls(), floor_half=WALL_CENTRE + 1.0)
        super().__init__(
            xml,
            CameraView(lookat=(0.0, -1.5, 0.0), distance=33.0, azimuth=90.0, elevation=-65.0),
            goal_threshold=(0.5, 0.5, 0.2),
            subgoal_threshold=(0.5, 0.5, 0.2, 0.5, 0.5),
            subgoal_xy_half_range=WALL_CENTRE - WALL_HALF_THICKNESS,
            render_mode=render_mode,
        )

    def _start_episode(self) -> np.ndarray:
        """A goal anywhere in +-9.5, the ant at rest more than 8 from it."""
        goal_xy = self.np_random.uniform(-SAMPLE_HALF, SAMPLE_HALF, size=2)
        goal = np.concatenate([goal_xy, [self.goal_height()]])
        while True:
            start_xy = self.np_random.uniform(-SAMPLE_HALF, SAMPLE_HALF, size=2)
            if np.linalg.norm(start_xy - goal_xy) > MIN_START_GOAL_DISTANCE:
                break
        self.set_state(*self.start_configuration(start_xy))
        return goal
