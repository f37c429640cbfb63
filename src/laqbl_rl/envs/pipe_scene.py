"""The piping-inspection scene of the LAQBL paper (Section VI.C, "Piping Inspection by Robot Arm") on
ManiSkill3 / SAPIEN: a Panda with a camera on its hand in front of a panel with pipes.

The paper built its scene in Isaac Gym and shows it only in a figure; this one follows its description:
the arm's depth motion is fixed, its hand camera (80x60 RGB) visits the cells of a 6x4 grid on a plane
in front of the panel, and 10 propositions sit on fixed cells (pipe joints, a valve, ...), plus one
gauge ("meter") cell whose reading, normal or abnormal, is the uncertain event.

Importing this module imports ``mani_skill`` and registers ``laqbl/PipeInspection-v0``:

    import gymnasium as gym, laqbl_rl.envs.pipe_scene
    env = gym.make("laqbl/PipeInspection-v0").unwrapped   # CPU sim and render backends by default
    env.set_gauge(abnormal=True); env.move_to_cell(1, 2)
    image = env.render_hand_camera()                      # uint8 numpy [60, 80, 3]

**Scene** (all primitives with coloured materials, static except the gauge needle). A dark panel whose
front face is the plane x = ``PANEL_X`` carries 24 pastel tiles, one per cell, each a slightly
different colour, with a 5-square asset tag (the cell index in binary, dark = 1) at its lower left, so
that every cell's image differs even where the cell has no event. Steel pipes run over the tiles; the
events (see :data:`EVENT_LAYOUT`) are fittings of distinct shapes and colours. The gauge is a white
dial with a green (normal) and a red (abnormal) zone of tick marks and a black needle; the needle
points into the green zone (:data:`NEEDLE_NORMAL_DEG`, up-left) or the red zone
(:data:`NEEDLE_ABNORMAL_DEG`, down-right) according to :attr:`PipeInspectionEnv.gauge_abnormal`, set
by :meth:`~PipeInspectionEnv.set_gauge` or by ``reset(options={"gauge": "normal" | "abnormal"})``.

**Cells.** Cell (row, col), row 0 at the top and col 0 on the image's left, is centred at
``y = (2.5 - col) * CELL_PITCH``, ``z = GRID_CENTRE_Z + (1.5 - row) * CELL_PITCH``; the hand's tool
centre point (``panda_hand_tcp``) visits ``x = TCP_X`` with the hand horizontal, pointing at the panel
(+x). The camera is mounted on ``panda_hand_tcp`` looking along the hand (+x world), upright.

**Arm.** The joint positions of the 24 viewpoints are solved once, at construction, with SAPIEN's
pinocchio model (``create_pinocchio_model().compute_inverse_kinematics``, CLIK), each cell seeded with a
neighbour's solution so that the arm's configurations vary smoothly over the grid; the solver ignores
joint limits, so angles are wrapped into the limits and a solution outside them raises. A move is
``robot.set_qpos`` (the CPU backend updates link poses without a physics step): the TCP is then within
a millimetre of the cell's target (checked at construction). ``step()`` (ManiSkill's physics with the
default ``pd_joint_pos`` controller) is not used by :class:`laqbl_rl.envs.pipe.PipeLTLEnv`.

**Rendering.** The hand camera never sees the robot, so the robot's links are hidden (render visibility
0) while it renders: the images are identical and rendering is 4-5x faster on lavapipe (135k robot
triangles otherwise fill most of the frame). :meth:`~PipeInspectionEnv.render_overview` shows the arm.
Rendering needs a Vulkan driver: :func:`check_vulkan` raises :class:`VulkanDriverError` with the fix
(``scripts/install_vulkan.sh``) before SAPIEN gets to fail obscurely.
"""

from __future__ import annotations

import colorsys
import math
from typing import ClassVar

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env

from .pipe_layout import EVENT_LAYOUT, EVENTS, GAUGE_CELL, GRID_COLS, GRID_ROWS, IMAGE_HEIGHT, IMAGE_WIDTH, START_CELL
from .vulkan import VulkanDriverError, check_vulkan, vulkan_fix_message

__all__ = [
    "ENV_ID",
    "EVENTS",
    "EVENT_LAYOUT",
    "GAUGE_CELL",
    "START_CELL",
    "PipeInspectionEnv",
    "cell_target",
    "make_scene",
]

ENV_ID = "laqbl/PipeInspection-v0"

# -- geometry (metres; the Panda's base at the origin, facing +x) ---------------------------------------
CELL_PITCH = 0.11  #: distance between neighbouring cell centres
GRID_CENTRE_Z = 0.855  #: height of the grid's centre (rows at z = 1.02, 0.91, 0.80, 0.69)
TCP_X = 0.45  #: the plane the TCP moves in
PANEL_X = 0.63  #: the panel's front face (the camera is 0.18 m away)
PIPE_X = PANEL_X - 0.035  #: axis plane of the pipes
PIPE_R = 0.0135
CAMERA_FOVY = 0.73  #: vertical field of view (rad): ~0.14 m of panel, a bit more than a cell
#: the hand horizontal, pointing along world +x (wxyz); the camera's mount pose uses the same rotation
HAND_QUAT = (0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5))
NEEDLE_NORMAL_DEG = -40.0  #: needle angle, clockwise from "up" as the camera sees it: in the green zone
NEEDLE_ABNORMAL_DEG = 115.0  #: in the red zone
DIAL_MIN_DEG, DIAL_MAX_DEG, DIAL_RED_FROM_DEG = -135.0, 135.0, 60.0
IK_TOLERANCE_M = 1e-3  #: largest accepted TCP position error of a solved cell


def cell_target(row: int, col: int) -> tuple[float, float, float]:
    """World position (x, y, z) of the TCP at cell (row, col)."""
    return (TCP_X, (2.5 - col) * CELL_PITCH, GRID_CENTRE_Z + (1.5 - row) * CELL_PITCH)


def _yz(row: float, col: float) -> tuple[float, float]:
    _, y, z = cell_target(row, col)
    return y, z


# -- the ManiSkill env ------------------------------------------------------------------------------------
_S = math.sqrt(0.5)
_ALONG_Y = (_S, 0.0, 0.0, _S)  # cylinder axis (local x) -> world y
_ALONG_Z = (_S, 0.0, -_S, 0.0)  # cylinder axis (local x) -> world z
_ALONG_X = (1.0, 0.0, 0.0, 0.0)  # cylinder axis along x: a disc facing the camera


def _mat(rgb, metallic=0.0, roughness=0.6):
    m = sapien.render.RenderMaterial()
    m.base_color = [float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0]
    m.metallic = metallic
    m.roughness = roughness
    return m


def _rot_x(deg: float) -> tuple[float, float, float, float]:
    """Rotation about world x (the panel normal) by ``deg``: clockwise as the camera sees it."""
    h = math.radians(deg) / 2
    return (math.cos(h), math.sin(h), 0.0, 0.0)


def _dial_point(centre_yz, radius, deg):
    """(y, z) of a point on a dial at angle ``deg`` clockwise from up (the camera looks along +x, +y left)."""
    a = math.radians(deg)
    return centre_yz[0] - radius * math.sin(a), centre_yz[1] + radius * math.cos(a)


STEEL = (0.58, 0.60, 0.64)
COLOURS = {
    "panel": (0.16, 0.18, 0.21), "elbow": (0.95, 0.50, 0.08), "tee": (0.12, 0.32, 0.92),
    "cross": (0.55, 0.18, 0.80), "flange": (0.55, 0.08, 0.08), "valve": (0.92, 0.08, 0.08),
    "coupling": (0.97, 0.85, 0.10), "reducer": (0.05, 0.70, 0.70), "cap": (0.10, 0.60, 0.18),
    "union": (0.80, 0.58, 0.20), "drain": (0.92, 0.25, 0.72), "dial": (0.97, 0.97, 0.95),
    "rim": (0.08, 0.08, 0.09), "needle": (0.03, 0.03, 0.03), "green": (0.05, 0.70, 0.15),
    "red": (0.90, 0.05, 0.05), "tag_on": (0.05, 0.05, 0.08), "tag_off": (0.98, 0.98, 0.98),
}


def tile_colour(row: int, col: int) -> tuple[float, float, float]:
    """The pastel background colour of a cell's tile (hue by column, lightness by row)."""
    return colorsys.hsv_to_rgb(col / GRID_COLS, 0.16 + 0.05 * row, 0.88 - 0.07 * row)


@register_env(ENV_ID, max_episode_steps=200)
class PipeInspectionEnv(BaseEnv):
    """Panda + hand camera in front of the pipe panel (module docstring). Extra API beyond ManiSkill's:

    * :meth:`move_to_cell` (row, col): ``set_qpos`` to the cell's IK solution; :attr:`cell` is the current one.
    * :meth:`set_gauge` (abnormal: bool): the needle's reading; :attr:`gauge_abnormal`.
    * :meth:`render_hand_camera` -> uint8 [60, 80, 3]: the hand camera with the robot hidden.
    * :meth:`render_overview` -> uint8 [H, W, 3]: a view of the whole scene, arm included.
    * :attr:`cell_qpos` float [4, 6, 9]: the joint positions of every cell (arm + fingers).
    """

    SUPPORTED_ROBOTS: ClassVar[list] = ["panda"]

    def __init__(self, *args, robot_uids="panda", gauge: str = "normal", **kwargs):
        kwargs.setdefault("sim_backend", "cpu")
        kwargs.setdefault("render_backend", "cpu")
        kwargs.setdefault("obs_mode", "none")
        kwargs.setdefault("reward_mode", "none")
        if gauge not in ("normal", "abnormal"):
            raise ValueError(f"gauge must be 'normal' or 'abnormal', got {gauge!r}")
        render_device = "cuda" if str(kwargs["render_backend"]).startswith(("gpu", "cuda")) else "cpu"
        check_vulkan(render_device)
        self.gauge_abnormal = gauge == "abnormal"
        self.cell = START_CELL
        self._robot_hidden = False
        self.cell_qpos = None
        try:
            super().__init__(*args, robot_uids=robot_uids, **kwargs)
        except RuntimeError as e:  # a driver failure the probe did not catch
            if any(k in str(e) for k in ("ErrorIncompatibleDriver", "ErrorFeatureNotPresent", "rendering device")):
                raise VulkanDriverError(vulkan_fix_message(f"SAPIEN: {e}")) from None
            raise
        self._solve_cells()
        self.move_to_cell(*START_CELL)

    # -- ManiSkill hooks ---------------------------------------------------------------------------------
    @property
    def _default_sensor_configs(self):
        mount = self.agent.robot.links_map["panda_hand_tcp"]
        return [CameraConfig("hand_camera", pose=sapien.Pose(p=[0.0, 0.0, 0.0], q=list(HAND_QUAT)),
                             width=IMAGE_WIDTH, height=IMAGE_HEIGHT, fov=CAMERA_FOVY, near=0.01, far=5.0,
                             mount=mount)]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at(eye=[-0.5, 0.45, 1.4], target=[0.55, -0.02, 0.82])
        return [CameraConfig("render_camera", pose=pose, width=320, height=240, fov=0.9, near=0.01, far=10.0)]

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[0.0, 0.0, 0.0]))

    def _load_lighting(self, options: dict):
        self.scene.set_ambient_light([0.45, 0.45, 0.45])
        self.scene.add_directional_light([1.0, 0.35, -0.6], [0.9, 0.9, 0.9])
        self.scene.add_directional_light([1.0, -0.5, -0.2], [0.35, 0.35, 0.35])

    def _load_scene(self, options: dict):
        b = self.scene.create_actor_builder()
        self._build_panel(b)
        self._build_pipes(b)
        self._build_fittings(b)
        self._build_dial(b)
        b.initial_pose = sapien.Pose()
        self.panel = b.build_static(name="pipe_panel")
        room = self.scene.create_actor_builder()  # seen only by the overview camera
        room.add_box_visual(sapien.Pose(p=[0.3, 0.0, -0.005]), [1.5, 1.5, 0.005], material=_mat((0.55, 0.55, 0.52)))
        room.add_box_visual(sapien.Pose(p=[0.95, 0.0, 1.0]), [0.01, 1.5, 1.0], material=_mat((0.80, 0.78, 0.72)))
        room.add_box_visual(sapien.Pose(p=[-0.3, -1.2, 1.0]), [1.3, 0.01, 1.0], material=_mat((0.72, 0.72, 0.68)))
        room.add_box_visual(sapien.Pose(p=[PANEL_X + 0.15, 0.0, 0.35]), [0.14, 0.2, 0.35],
                            material=_mat((0.35, 0.37, 0.40)))  # the panel's stand
        room.initial_pose = sapien.Pose()
        self.room = room.build_static(name="room")
        nb = self.scene.create_actor_builder()
        length, width = 0.032, 0.0068
        # the needle: a kinematic actor rotating about its pivot (the dial centre), drawn along its local +z
        nb.add_box_visual(sapien.Pose(p=[0.0, 0.0, length / 2 - 0.006]), [0.0015, width / 2, length / 2],
                          material=_mat(COLOURS["needle"]))
        nb.add_cylinder_visual(sapien.Pose(p=[-0.002, 0.0, 0.0], q=list(_ALONG_X)), 0.0055, 0.0015,
                               material=_mat(COLOURS["needle"]))
        nb.initial_pose = self._needle_pose()
        self.needle = nb.build_kinematic(name="gauge_needle")

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        gauge = (options or {}).get("gauge", None)
        if gauge is not None:
            if gauge not in ("normal", "abnormal"):
                raise ValueError(f"options['gauge'] must be 'normal' or 'abnormal', got {gauge!r}")
            self.gauge_abnormal = gauge == "abnormal"
        self.needle.set_pose(self._needle_pose())
        if self.cell_qpos is not None:
            self.move_to_cell(*self.cell)

    def evaluate(self):
        return {}

    def compute_dense_reward(self, obs, action, info):
        return torch.zeros(self.num_envs, device=self.device)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)

    # -- scene construction --------------------------------------------------------------------------------
    @staticmethod
    def _build_panel(b):
        # the board: spans the grid plus a margin
        half_y, half_z = 3 * CELL_PITCH + 0.08, 2 * CELL_PITCH + 0.08
        b.add_box_visual(sapien.Pose(p=[PANEL_X + 0.01, 0.0, GRID_CENTRE_Z]), [0.01, half_y, half_z],
                         material=_mat(COLOURS["panel"]))
        tile = CELL_PITCH / 2 - 0.003
        sq = 0.0065  # tag square side
        for r in range(GRID_ROWS):
            for c in range(GRID_COLS):
                y, z = _yz(r, c)
                b.add_box_visual(sapien.Pose(p=[PANEL_X - 0.001, y, z]), [0.001, tile, tile],
                                 material=_mat(tile_colour(r, c)))
                index = r * GRID_COLS + c
                for bit in range(5):  # most significant bit on the left (image left = +y)
                    on = (index >> (4 - bit)) & 1
                    ty = y + tile - 0.008 - bit * (sq + 0.002) - sq / 2
                    tz = z - tile + 0.008 + sq / 2
                    b.add_box_visual(sapien.Pose(p=[PANEL_X - 0.0025, ty, tz]), [0.0008, sq / 2, sq / 2],
                                     material=_mat(COLOURS["tag_on" if on else "tag_off"]))

    @staticmethod
    def _pipe_h(b, row, c0, c1, radius=PIPE_R, colour=STEEL):
        """A horizontal pipe along row ``row`` from column c0 to c1 (fractional columns allowed)."""
        (y0, z), (y1, _) = _yz(row, c0), _yz(row, c1)
        b.add_cylinder_visual(sapien.Pose(p=[PIPE_X, (y0 + y1) / 2, z], q=list(_ALONG_Y)), radius,
                              abs(y0 - y1) / 2, material=_mat(colour, metallic=0.6, roughness=0.35))

    @staticmethod
    def _pipe_v(b, col, r0, r1, radius=PIPE_R, colour=STEEL):
        (y, z0), (_, z1) = _yz(r0, col), _yz(r1, col)
        b.add_cylinder_visual(sapien.Pose(p=[PIPE_X, y, (z0 + z1) / 2], q=list(_ALONG_Z)), radius,
                              abs(z0 - z1) / 2, material=_mat(colour, metallic=0.6, roughness=0.35))

    def _build_pipes(self, b):
        edge_c_left, edge_c_right = -0.72, GRID_COLS - 1 + 0.72  # the panel's side edges
        edge_r_bottom = GRID_ROWS - 1 + 0.72
        self._pipe_h(b, 0, 0, edge_c_right)  # row 0: elbow - tee - flange - off the right edge
        self._pipe_v(b, 0, 0, edge_r_bottom)  # col 0: elbow - cross - off the bottom
        self._pipe_v(b, 2, 0, 1 - 0.05)  # the gauge's stub below the tee
        self._pipe_h(b, 2, edge_c_left, 5)  # row 2: cross - coupling - start - valve - reducer
        self._pipe_h(b, 2, 5, edge_c_right, radius=PIPE_R * 0.6)  # thinner after the reducer
        self._pipe_h(b, 3, 2, edge_c_right)  # row 3: cap - union - off the right edge
        # the drain is on a stub coming out of the panel (below)

    def _build_fittings(self, b):
        L = EVENT_LAYOUT
        fx = PIPE_X

        def sleeve(y, z, along, radius, half, colour, dy=0.0, dz=0.0):
            b.add_cylinder_visual(sapien.Pose(p=[fx, y + dy, z + dz], q=list(along)), radius, half,
                                  material=_mat(colour, metallic=0.2, roughness=0.5))

        # elbow (0,0): a ball at the corner and two sleeves (to the right, downwards)
        y, z = _yz(*L["elbow"])
        b.add_sphere_visual(sapien.Pose(p=[fx, y, z]), 0.024, material=_mat(COLOURS["elbow"]))
        sleeve(y, z, _ALONG_Y, 0.019, 0.018, COLOURS["elbow"], dy=-0.022)
        sleeve(y, z, _ALONG_Z, 0.019, 0.018, COLOURS["elbow"], dz=-0.022)
        # tee (0,2): a block with three sleeves (left, right, down)
        y, z = _yz(*L["tee"])
        b.add_box_visual(sapien.Pose(p=[fx, y, z]), [0.021, 0.021, 0.021], material=_mat(COLOURS["tee"]))
        sleeve(y, z, _ALONG_Y, 0.018, 0.012, COLOURS["tee"], dy=0.028)
        sleeve(y, z, _ALONG_Y, 0.018, 0.012, COLOURS["tee"], dy=-0.028)
        sleeve(y, z, _ALONG_Z, 0.018, 0.012, COLOURS["tee"], dz=-0.028)
        # flange (0,4): two wide discs across the pipe with bolt heads
        y, z = _yz(*L["flange"])
        for dy in (-0.006, 0.006):
            sleeve(y, z, _ALONG_Y, 0.040, 0.005, COLOURS["flange"], dy=dy)
        for k in range(6):
            a = 2 * math.pi * k / 6
            b.add_box_visual(sapien.Pose(p=[fx - 0.031 * math.cos(a), y, z + 0.031 * math.sin(a)]),
                             [0.004, 0.013, 0.004], material=_mat((0.2, 0.2, 0.2), metallic=0.7))
        # drain (1,4): a stub out of the panel, a small valve body, a lever and a spout pointing down
        y, z = _yz(*L["drain"])
        b.add_cylinder_visual(sapien.Pose(p=[(PANEL_X + fx) / 2 - 0.005, y, z], q=list(_ALONG_X)), 0.011,
                              (PANEL_X - fx) / 2 + 0.005, material=_mat(STEEL, metallic=0.6, roughness=0.35))
        b.add_box_visual(sapien.Pose(p=[fx - 0.010, y, z]), [0.016, 0.017, 0.017], material=_mat(COLOURS["drain"]))
        b.add_box_visual(sapien.Pose(p=[fx - 0.030, y - 0.020, z + 0.012], q=list(_rot_x(-20))),
                         [0.004, 0.032, 0.0045], material=_mat(COLOURS["drain"]))
        b.add_cylinder_visual(sapien.Pose(p=[fx - 0.010, y, z - 0.033], q=list(_ALONG_Z)), 0.008, 0.018,
                              material=_mat(STEEL, metallic=0.6, roughness=0.35))
        # cross (2,0): a block with four sleeves
        y, z = _yz(*L["cross"])
        b.add_box_visual(sapien.Pose(p=[fx, y, z]), [0.022, 0.022, 0.022], material=_mat(COLOURS["cross"]))
        for dy, dz, along in ((0.029, 0, _ALONG_Y), (-0.029, 0, _ALONG_Y), (0, 0.029, _ALONG_Z), (0, -0.029, _ALONG_Z)):
            sleeve(y, z, along, 0.018, 0.011, COLOURS["cross"], dy=dy, dz=dz)
        # coupling (2,1): a long sleeve with two rings
        y, z = _yz(*L["coupling"])
        sleeve(y, z, _ALONG_Y, 0.019, 0.026, COLOURS["coupling"])
        for dy in (-0.024, 0.024):
            sleeve(y, z, _ALONG_Y, 0.022, 0.003, (0.55, 0.45, 0.05), dy=dy)
        # valve (2,3): a body on the pipe, a stem towards the camera and a red handwheel with spokes
        y, z = _yz(*L["valve"])
        b.add_box_visual(sapien.Pose(p=[fx, y, z]), [0.020, 0.024, 0.020], material=_mat((0.25, 0.27, 0.30), 0.5))
        b.add_cylinder_visual(sapien.Pose(p=[fx - 0.035, y, z], q=list(_ALONG_X)), 0.005, 0.018,
                              material=_mat(STEEL, metallic=0.6))
        b.add_cylinder_visual(sapien.Pose(p=[fx - 0.052, y, z], q=list(_ALONG_X)), 0.037, 0.004,
                              material=_mat(COLOURS["valve"]))
        b.add_cylinder_visual(sapien.Pose(p=[fx - 0.054, y, z], q=list(_ALONG_X)), 0.027, 0.004,
                              material=_mat((0.35, 0.05, 0.05)))
        for k in range(3):
            b.add_box_visual(sapien.Pose(p=[fx - 0.058, y, z], q=list(_rot_x(60 * k))), [0.002, 0.004, 0.030],
                             material=_mat(COLOURS["valve"]))
        # reducer (2,5): steps from the pipe's diameter to the thinner one
        y, z = _yz(*L["reducer"])
        for k, radius in enumerate((0.024, 0.020, 0.016, 0.012)):
            sleeve(y, z, _ALONG_Y, radius, 0.008, COLOURS["reducer"], dy=0.024 - 0.016 * k)
        # cap (3,2): the end of row 3's pipe: a sleeve and a dome
        y, z = _yz(*L["cap"])
        sleeve(y, z, _ALONG_Y, 0.020, 0.014, COLOURS["cap"], dy=-0.004)
        b.add_sphere_visual(sapien.Pose(p=[fx, y + 0.010, z]), 0.020, material=_mat(COLOURS["cap"]))
        # union (3,4): a hexagonal nut (three rotated boxes) between two collars
        y, z = _yz(*L["union"])
        for k in range(3):
            b.add_box_visual(sapien.Pose(p=[fx, y, z], q=list(_rot_x(60 * k))), [0.026, 0.012, 0.015],
                             material=_mat(COLOURS["union"], metallic=0.5))
        for dy in (-0.019, 0.019):
            sleeve(y, z, _ALONG_Y, 0.019, 0.006, (0.55, 0.40, 0.12), dy=dy)

    def _dial_centre(self):
        return _yz(*GAUGE_CELL)

    def _build_dial(self, b):
        y, z = self._dial_centre()
        face_x = fx = PIPE_X - 0.012
        # case (black rim) and white face, facing the camera
        b.add_cylinder_visual(sapien.Pose(p=[fx + 0.010, y, z], q=list(_ALONG_X)), 0.045, 0.012,
                              material=_mat(COLOURS["rim"]))
        b.add_cylinder_visual(sapien.Pose(p=[face_x - 0.0025, y, z], q=list(_ALONG_X)), 0.039, 0.0005,
                              material=_mat(COLOURS["dial"], roughness=0.9))
        tick_x = face_x - 0.0035
        # zones: tick marks from DIAL_MIN to DIAL_MAX; green up to 30 deg, red from DIAL_RED_FROM
        deg = DIAL_MIN_DEG
        while deg <= DIAL_MAX_DEG + 1e-6:
            if deg >= DIAL_RED_FROM_DEG:
                colour, length, width = COLOURS["red"], 0.011, 0.0055
            elif deg <= 30.0:
                colour, length, width = COLOURS["green"], 0.011, 0.0055
            else:
                colour, length, width = (0.1, 0.1, 0.1), 0.008, 0.003
            ty, tz = _dial_point((y, z), 0.031, deg)
            b.add_box_visual(sapien.Pose(p=[tick_x, ty, tz], q=list(_rot_x(deg))), [0.0008, width / 2, length / 2],
                             material=_mat(colour))
            deg += 15.0
        self._needle_x = face_x - 0.0055

    def _needle_pose(self) -> sapien.Pose:
        y, z = self._dial_centre()
        deg = NEEDLE_ABNORMAL_DEG if self.gauge_abnormal else NEEDLE_NORMAL_DEG
        return sapien.Pose(p=[self._needle_x, y, z], q=list(_rot_x(deg)))

    # -- arm ------------------------------------------------------------------------------------------------
    def _solve_cells(self) -> None:
        robot = self.agent.robot
        art = robot._objs[0]  # the sapien PhysxArticulation (CPU backend: one env)
        self._art = art
        links = [link.name for link in art.get_links()]
        tcp = next(i for i, name in enumerate(links) if name.endswith("panda_hand_tcp"))
        model = art.create_pinocchio_model()
        limits = art.get_qlimits()  # [9, 2]
        lo, hi = limits[:, 0], limits[:, 1]
        rest = np.asarray(self.agent.keyframes["rest"].qpos, dtype=np.float64)
        mask = np.array([1] * 7 + [0, 0], dtype=np.int32)  # the fingers stay open
        qpos = np.zeros((GRID_ROWS, GRID_COLS, art.dof))
        # seed each cell with a neighbour's solution: the start row first, then outwards
        order = [(r, c) for r in range(GRID_ROWS) for c in range(GRID_COLS)]
        order.sort(key=lambda rc: (abs(rc[0] - START_CELL[0]) + abs(rc[1] - START_CELL[1])))
        solved: dict = {}
        for r, c in order:
            nbrs = [solved[n] for n in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)) if n in solved]
            seed = nbrs[0] if nbrs else rest
            target = sapien.Pose(p=list(cell_target(r, c)), q=list(HAND_QUAT))
            q, ok, _ = model.compute_inverse_kinematics(tcp, target, initial_qpos=seed, active_qmask=mask,
                                                        eps=1e-5, max_iterations=2000)
            q = np.asarray(q, dtype=np.float64)
            # CLIK ignores joint limits: wrap revolute angles into them where 2*pi shifts help
            for j in range(7):
                for shift in (0.0, -2 * math.pi, 2 * math.pi):
                    if lo[j] - 1e-6 <= q[j] + shift <= hi[j] + 1e-6:
                        q[j] += shift
                        break
            q[7:] = rest[7:]
            if not ok or np.any(q < lo - 1e-6) or np.any(q > hi + 1e-6):
                raise RuntimeError(f"pipe scene: no IK solution within the Panda's joint limits for cell {(r, c)}"
                                   f" (success={ok}, qpos={np.round(q, 3).tolist()})")
            solved[(r, c)] = q
            qpos[r, c] = q
        self.cell_qpos = qpos.astype(np.float32)
        # check: the TCP lands on every target (set_qpos updates link poses on the CPU backend)
        tcp_link = robot.links_map["panda_hand_tcp"]
        worst = 0.0
        for r in range(GRID_ROWS):
            for c in range(GRID_COLS):
                art.set_qpos(self.cell_qpos[r, c])
                p = tcp_link.pose.p.reshape(-1, 3)[0].cpu().numpy()
                worst = max(worst, float(np.abs(p - np.asarray(cell_target(r, c))).max()))
        if worst > IK_TOLERANCE_M:
            raise RuntimeError(f"pipe scene: the TCP misses a cell centre by {worst * 1000:.2f} mm after set_qpos")
        self.ik_error_m = worst

    def move_to_cell(self, row: int, col: int) -> None:
        """Put the arm at cell (row, col): ``set_qpos`` to the solved joint positions."""
        if not (0 <= row < GRID_ROWS and 0 <= col < GRID_COLS):
            raise ValueError(f"cell {(row, col)} is outside the {GRID_ROWS}x{GRID_COLS} grid")
        self._art.set_qpos(self.cell_qpos[row, col])
        self._art.set_qvel(np.zeros(self._art.dof, dtype=np.float32))
        self.cell = (int(row), int(col))

    def set_gauge(self, abnormal: bool) -> None:
        """Set the gauge's reading: the needle in the red (abnormal) or green (normal) zone."""
        self.gauge_abnormal = bool(abnormal)
        self.needle.set_pose(self._needle_pose())

    # -- rendering ------------------------------------------------------------------------------------------
    def _robot_render_bodies(self):
        if not hasattr(self, "_robot_bodies"):
            bodies = []
            for link in self._art.get_links():
                comp = link.entity.find_component_by_type(sapien.render.RenderBodyComponent)
                if comp is not None:
                    bodies.append(comp)
            self._robot_bodies = bodies
        return self._robot_bodies

    def _set_robot_visible(self, visible: bool) -> None:
        if self._robot_hidden != (not visible):
            for comp in self._robot_render_bodies():
                comp.visibility = 1.0 if visible else 0.0
            self._robot_hidden = not visible

    def render_hand_camera(self, hide_robot: bool = True) -> np.ndarray:
        """uint8 [60, 80, 3]: the hand camera at the current cell (robot hidden unless ``hide_robot=False``)."""
        self._set_robot_visible(not hide_robot)
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        cam = self.scene.sensors["hand_camera"]
        cam.capture()
        rgb = cam.get_obs(rgb=True, depth=False, position=False, segmentation=False)["rgb"]
        return rgb[0].cpu().numpy() if isinstance(rgb, torch.Tensor) else np.asarray(rgb)[0]

    def render_overview(self) -> np.ndarray:
        """uint8 [240, 320, 3]: the scene from behind and above the arm, the arm visible."""
        self._set_robot_visible(True)
        img = self.render_rgb_array("render_camera")
        return img[0].cpu().numpy() if isinstance(img, torch.Tensor) else np.asarray(img)[0]

    def render_all_cells(self) -> np.ndarray:
        """uint8 [4, 6, 60, 80, 3]: the hand camera's image of every cell at the current gauge reading."""
        keep = self.cell
        out = np.zeros((GRID_ROWS, GRID_COLS, IMAGE_HEIGHT, IMAGE_WIDTH, 3), dtype=np.uint8)
        for r in range(GRID_ROWS):
            for c in range(GRID_COLS):
                self.move_to_cell(r, c)
                out[r, c] = self.render_hand_camera()
        self.move_to_cell(*keep)
        return out


def make_scene(**kwargs) -> PipeInspectionEnv:
    """``gym.make(ENV_ID, **kwargs).unwrapped``, after :func:`check_vulkan` (the CPU backends by default)."""
    import gymnasium as gym

    check_vulkan("cuda" if str(kwargs.get("render_backend", "cpu")).startswith(("gpu", "cuda")) else "cpu")
    return gym.make(ENV_ID, **kwargs).unwrapped
