"""PointFourRooms: a point in four rooms with walls, the built-in task that needs no simulator.

The arena is the square [-1, 1]^2, split into four rooms by a cross of walls (half-thickness 0.05)
with one doorway (width 0.5, centred at +-0.5) in each of the four wall arms. The state is the
point's position (x, y); an action in [-1, 1]^2 moves it by up to 0.15 per axis. The point is
kinematic (its action is its displacement, it keeps no velocity), so a step is cheap and the task
is learned in minutes, while it still needs subgoals through the doorways: start and goal always
lie in different rooms, as in the paper's Ant four rooms.

Movement is resolved one axis at a time against axis-aligned wall boxes, so the point slides
along a wall it runs into and can never tunnel through one.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from chac.envs.base import GOAL_RGB, SUBGOAL_RGB, HookedGoalEnv, goal_observation_space

ARENA_HALF = 1.0
"""The arena is [-ARENA_HALF, ARENA_HALF]^2."""
WALL_HALF = 0.05
"""Half-thickness of the inner walls."""
DOOR_CENTRE = 0.5
"""Distance of each doorway's centre from the arena centre, along its wall."""
DOOR_HALF = 0.25
"""Half-width of each doorway."""
MAX_STEP = 0.15
"""Largest displacement per axis of one action."""
ROOM_MARGIN = 0.15
"""Starts and goals keep this far from every wall: abs coordinate in [ROOM_MARGIN, 1 - ROOM_MARGIN]."""


def _wall_boxes() -> np.ndarray:
    """Inner walls as boxes (xmin, xmax, ymin, ymax): the two arms of each axis, with doorways."""
    lo, hi = DOOR_CENTRE - DOOR_HALF, DOOR_CENTRE + DOOR_HALF
    # Solid stretches along one wall line: from (beyond) the outer wall to a doorway, and between
    # the doorways; reaching past the arena keeps a point on the outer edge from slipping in.
    edge = ARENA_HALF + WALL_HALF
    stretches = [(-edge, -hi), (-lo, lo), (hi, edge)]
    boxes = []
    for a, b in stretches:
        boxes.append((-WALL_HALF, WALL_HALF, a, b))  # vertical wall along x = 0
        boxes.append((a, b, -WALL_HALF, WALL_HALF))  # horizontal wall along y = 0
    return np.array(boxes, dtype=np.float64)


WALL_BOXES = _wall_boxes()


def move(position: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """The position after trying to move by ``delta``, stopped by the outer and inner walls."""
    x, y = float(position[0]), float(position[1])
    for axis in (0, 1):
        start = x if axis == 0 else y
        other = y if axis == 0 else x
        target = float(np.clip(start + delta[axis], -ARENA_HALF, ARENA_HALF))
        for box in WALL_BOXES:
            lo, hi = (box[0], box[1]) if axis == 0 else (box[2], box[3])
            olo, ohi = (box[2], box[3]) if axis == 0 else (box[0], box[1])
            if not olo < other < ohi:
                continue
            if start <= lo < target:  # moving up the axis into the box's low face
                target = lo
            elif target < hi <= start:  # moving down the axis into its high face
                target = hi
        if axis == 0:
            x = target
        else:
            y = target
    return np.array([x, y])


def room_of(position: np.ndarray) -> int:
    """Index 0..3 of the room (quadrant) holding a position."""
    return int(position[0] >= 0) + 2 * int(position[1] >= 0)


class PointFourRoomsEnv(HookedGoalEnv):
    """A kinematic point in four rooms; start and goal in different rooms."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, goal_threshold: float = 0.1):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = goal_observation_space(2, goal_dim=2, bound=ARENA_HALF)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.goal_threshold = np.full(2, goal_threshold)
        self.subgoal_threshold = np.full(2, goal_threshold)
        self.subgoal_offset = np.zeros(2)
        self.subgoal_half_range = np.full(2, ARENA_HALF)
        self.set_input_bounds_from_subgoals({0: 0, 1: 1}, [0, 1])
        self.position = np.zeros(2)
        self.goal = np.zeros(2)
        self.subgoals = []

    # --- HAC's view of the task -------------------------------------------------------------
    def project_to_goal(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state)[..., :2]

    def project_to_subgoal(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state)[..., :2]

    # --- the episode: HookedGoalEnv's hooks ---------------------------------------------------
    def _sample_in_room(self, room: int) -> np.ndarray:
        magnitude = self.np_random.uniform(ROOM_MARGIN, ARENA_HALF - ROOM_MARGIN, size=2)
        signs = np.array([1.0 if room & 1 else -1.0, 1.0 if room & 2 else -1.0])
        return magnitude * signs

    def state(self) -> np.ndarray:
        """The point's position."""
        return self.position.copy()

    def _start_episode(self) -> np.ndarray:
        """Goal and start in two different rooms."""
        goal_room = int(self.np_random.integers(4))
        start_room = (goal_room + int(self.np_random.integers(1, 4))) % 4
        goal = self._sample_in_room(goal_room)
        self.position = self._sample_in_room(start_room)
        return goal

    def _apply_action(self, action: np.ndarray) -> None:
        """The action, times MAX_STEP, is the point's displacement, stopped by the walls."""
        self.position = move(self.position, action * MAX_STEP)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        size = 256
        frame = np.full((size, size, 3), 245, dtype=np.uint8)

        def to_px(v: float) -> int:
            return int(np.clip((v + ARENA_HALF) / (2 * ARENA_HALF) * (size - 1), 0, size - 1))

        for xmin, xmax, ymin, ymax in WALL_BOXES:
            frame[size - 1 - to_px(ymax) : size - to_px(ymin), to_px(xmin) : to_px(xmax) + 1] = 60
        frame[:3], frame[-3:], frame[:, :3], frame[:, -3:] = 60, 60, 60, 60

        def dot(point: np.ndarray, colour: tuple[int, int, int], radius: int) -> None:
            cx, cy = to_px(point[0]), size - 1 - to_px(point[1])
            yy, xx = np.ogrid[:size, :size]
            frame[(xx - cx) ** 2 + (yy - cy) ** 2 <= radius**2] = colour

        dot(self.goal, GOAL_RGB, 7)
        for level, subgoal in enumerate(self.subgoals):
            dot(subgoal, SUBGOAL_RGB[level % len(SUBGOAL_RGB)], 5)
        dot(self.position, (30, 30, 30), 5)
        return frame
