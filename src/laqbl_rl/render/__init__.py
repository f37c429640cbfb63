"""Watching an agent: the grid's map as an image or text (:mod:`.draw`, used by the gymnasium adapter's
``render_mode``), the side panel of the belief (:mod:`.panel`) and episode videos (:mod:`.video`, used by
``python -m laqbl_rl.evaluate --video PATH``). Imports nothing from ``envs``, ``models`` or ``training``."""

from .draw import ansi_grid, draw_grid
from .panel import PanelInfo, draw_panel
from .video import VIDEO_SUFFIXES, EpisodeRecorder, Recording, check_video_path, record_video, write_video

__all__ = ["VIDEO_SUFFIXES", "EpisodeRecorder", "PanelInfo", "Recording", "ansi_grid", "check_video_path",
           "draw_grid", "draw_panel", "record_video", "write_video"]
