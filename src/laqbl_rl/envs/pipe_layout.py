"""The fixed layout of the piping-inspection task (paper Section VI.C): the 6x4 grid of viewpoints, where
the events and the gauge sit, the start cell and the camera's image size. Shared by the env
(:mod:`laqbl_rl.envs.pipe`), the renderers (:mod:`laqbl_rl.envs.pipe_render`) and the ManiSkill scene
that draws it (:mod:`laqbl_rl.envs.pipe_scene`). Constants only; imports nothing.
"""

__all__ = ["EVENTS", "EVENT_LAYOUT", "GAUGE_CELL", "GRID_COLS", "GRID_ROWS", "IMAGE_HEIGHT", "IMAGE_WIDTH",
           "N_CELLS", "START_CELL"]

GRID_ROWS, GRID_COLS = 4, 6  #: the 6x4 grid of viewpoints: 4 rows, 6 columns
N_CELLS = GRID_ROWS * GRID_COLS
IMAGE_HEIGHT, IMAGE_WIDTH = 60, 80  #: the hand camera's RGB image (the paper's 80x60)
#: the 10 event propositions (pipe joints, valves, ...), in the order of ``PipeLTLEnv.propositions[2:]``
EVENTS = ("elbow", "tee", "cross", "flange", "valve", "coupling", "reducer", "cap", "union", "drain")
#: (row, col) of each event. The map (G gauge, S start, . empty cell; row 0 is the top of the panel and
#: column 0 its left as the camera sees it):
#:
#:     row 0:  elbow  .         tee  .      flange  .
#:     row 1:  .      .         G    .      drain   .
#:     row 2:  cross  coupling  S    valve  .       reducer
#:     row 3:  .      .         cap  .      union   .
EVENT_LAYOUT = {
    "elbow": (0, 0), "tee": (0, 2), "flange": (0, 4),
    "drain": (1, 4),
    "cross": (2, 0), "coupling": (2, 1), "valve": (2, 3), "reducer": (2, 5),
    "cap": (3, 2), "union": (3, 4),
}
GAUGE_CELL = (1, 2)  #: the gauge ("meter"), the uncertain cell: normal or abnormal, drawn per episode
START_CELL = (2, 2)  #: every episode starts here: an empty cell (a pipe runs through it) below the gauge
