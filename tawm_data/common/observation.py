"""Meta-World's observation and action sizes (docs/design.md §3): [frame, previous frame, goal]."""

FRAME_DIM, GOAL_DIM, ACTION_DIM = 18, 3, 4
OBS_DIM = 2 * FRAME_DIM + GOAL_DIM  # 39
FRAME = slice(0, FRAME_DIM)
PREVIOUS_FRAME = slice(FRAME_DIM, 2 * FRAME_DIM)
GOAL = slice(2 * FRAME_DIM, OBS_DIM)
