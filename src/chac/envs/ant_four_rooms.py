"""AntFourRooms: the ant must walk through doorways into another room (HAC's Ant four rooms).

Outer walls centred at +-8.25 (half-thickness 0.25: inner faces at +-8, the subgoal bounds). A
central cross of two walls, each of half-size 3.5 x 0.5 (one along x, one along y), and four stubs
of half-size 0.75 x 0.5 centred at +-7.25 on the axes, which reach from the outer walls' inner
faces to abs coordinate 6.5. Between a stub and the cross each wall line has a doorway: abs
coordinate in [3.5, 6.5]. All walls are 2 m high. Motors have gear 15.

Rooms are the four quadrants. The goal lies in a random room with abs x and abs y uniform in
[3, 6.5] and height uniform in [0.45, 0.55]; the start lies in one of the three other rooms, with
the same ranges for its xy. Thresholds: end goal (0.4, 0.4, 0.2), subgoal (0.4, 0.4, 0.2, 0.8, 0.8).
"""

from __future__ import annotations

import numpy as np

from chac.envs.ant import AntEnv, ant_model_xml
from chac.envs.mujoco_base import CameraView

GEAR = 15.0
"""Gear of every motor."""
OUTER_WALL_CENTRE = 8.25
"""The four outer walls are centred at +-OUTER_WALL_CENTRE."""
OUTER_WALL_HALF_THICKNESS = 0.25
"""Inner faces of the outer walls at +-8."""
INNER_WALL_HALF_THICKNESS = 0.5
"""Half-thickness of the cross and the stubs."""
CROSS_HALF_LENGTH = 3.5
"""Each arm of the central cross reaches abs coordinate 3.5."""
STUB_CENTRE = 7.25
"""The stubs are centred at +-STUB_CENTRE on the axes."""
STUB_HALF_LENGTH = 0.75
"""The stubs reach from abs coordinate 6.5 to the outer walls' inner faces at 8."""
WALL_HALF_HEIGHT = 1.0
"""Walls are 2 m high."""
DOORWAY = (CROSS_HALF_LENGTH, STUB_CENTRE - STUB_HALF_LENGTH)
"""Each doorway spans abs coordinate 3.5 to 6.5 along its wall line."""
ROOM_RANGE = (3.0, 6.5)
"""Starts and goals: abs x and abs y uniform in this range, in their room's quadrant."""


def four_rooms_walls() -> list[tuple[str, tuple, tuple]]:
    z = WALL_HALF_HEIGHT
    outer_length = OUTER_WALL_CENTRE + OUTER_WALL_HALF_THICKNESS
    t, c = INNER_WALL_HALF_THICKNESS, OUTER_WALL_HALF_THICKNESS
    return [
        ("wall_east", (OUTER_WALL_CENTRE, 0.0, z), (c, outer_length, z)),
        ("wall_west", (-OUTER_WALL_CENTRE, 0.0, z), (c, outer_length, z)),
        ("wall_north", (0.0, OUTER_WALL_CENTRE, z), (outer_length, c, z)),
        ("wall_south", (0.0, -OUTER_WALL_CENTRE, z), (outer_length, c, z)),
        ("cross_x", (0.0, 0.0, z), (CROSS_HALF_LENGTH, t, z)),
        # The arm along y is split at the cross's centre: the same solid, but no two coplanar tops
        # overlap, which would flicker in rendered frames.
        ("cross_y_north", (0.0, (CROSS_HALF_LENGTH + t) / 2, z), (t, (CROSS_HALF_LENGTH - t) / 2, z)),
        ("cross_y_south", (0.0, -(CROSS_HALF_LENGTH + t) / 2, z), (t, (CROSS_HALF_LENGTH - t) / 2, z)),
        ("stub_east", (STUB_CENTRE, 0.0, z), (STUB_HALF_LENGTH, t, z)),
        ("stub_west", (-STUB_CENTRE, 0.0, z), (STUB_HALF_LENGTH, t, z)),
        ("stub_north", (0.0, STUB_CENTRE, z), (t, STUB_HALF_LENGTH, z)),
        ("stub_south", (0.0, -STUB_CENTRE, z), (t, STUB_HALF_LENGTH, z)),
    ]


def room_of(xy: np.ndarray) -> int:
    """Index 0..3 of the room (quadrant) holding a position: bit 0 for x >= 0, bit 1 for y >= 0."""
    return int(xy[0] >= 0) + 2 * int(xy[1] >= 0)


class AntFourRoomsEnv(AntEnv):
    """The ant in four rooms; start and goal in different rooms."""

    def __init__(self, render_mode: str | None = None):
        xml = ant_model_xml("ant_four_rooms", GEAR, four_rooms_walls(), floor_half=OUTER_WALL_CENTRE + 1.0)
        super().__init__(
            xml,
            CameraView(lookat=(0.0, -1.0, 0.0), distance=23.0, azimuth=90.0, elevation=-65.0),
            goal_threshold=(0.4, 0.4, 0.2),
            subgoal_threshold=(0.4, 0.4, 0.2, 0.8, 0.8),
            subgoal_xy_half_range=OUTER_WALL_CENTRE - OUTER_WALL_HALF_THICKNESS,
            render_mode=render_mode,
        )

    def _in_room(self, room: int) -> np.ndarray:
        magnitude = self.np_random.uniform(*ROOM_RANGE, size=2)
        return magnitude * np.array([1.0 if room & 1 else -1.0, 1.0 if room & 2 else -1.0])

    def _start_episode(self) -> np.ndarray:
        """A goal in a random room, the ant at rest in one of the three others."""
        goal_room = int(self.np_random.integers(4))
        start_room = (goal_room + int(self.np_random.integers(1, 4))) % 4
        goal = np.concatenate([self._in_room(goal_room), [self.goal_height()]])
        self.set_state(*self.start_configuration(self._in_room(start_room)))
        return goal
