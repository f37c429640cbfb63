"""Drawing a cell grid (the 7x7 grid world, the pipe's 6x4 viewpoints): an RGB image and a text map.

Pure numpy + PIL, no env import: the caller passes the map state, which the cell-grid envs expose
(:class:`~laqbl_rl.envs.cells.CellGridEnv`: ``event_map``, ``group_truth``, ``agent_pos``,
``propositions``, ``uncertain_groups``, ``toroidal``).

=================  ==================  ==========================================================
argument           type / shape        meaning
=================  ==================  ==========================================================
``event_map``      int [rows, cols]    the event code of each cell: a proposition index, ``-1``
                                       empty, ``-2 - g`` uncertain group ``g`` (the grid's ab cell)
``propositions``   tuple of str        the env's proposition names (index -> name)
``groups``         tuple of tuples     the uncertain groups (``(("a", "b"),)`` on the grid)
``truth``          int [G] or None     the proposition index each group stands for this episode
                                       (drawn small in the cell's corner: ``=a``); None: not drawn
``agent``          (row, col)          the agent's cell
``trail``          list of (row, col)  the cells visited this episode, oldest first
=================  ==================  ==========================================================

:func:`draw_grid` returns uint8 ``[H, W, 3]`` (``H = rows * cell``, ``W = cols * cell``);
:func:`ansi_grid` a text map (``@`` the agent, ``*`` a visited cell, ``.`` an empty one).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

__all__ = ["EMPTY_COLOUR", "cell_label", "draw_grid", "font", "prop_colour", "ansi_grid"]

EMPTY = -1
EMPTY_COLOUR = (245, 245, 240)
GROUP_COLOUR = (255, 214, 102)  #: the uncertain cells (ab, the gauge)
AGENT_COLOUR = (30, 30, 40)
TRAIL_COLOUR = (70, 110, 210)
GRID_LINE = (190, 190, 185)
#: one light colour per proposition index (the grid's c..l are 2..11; a, b are the ab cell's members)
PALETTE = ((255, 190, 120), (255, 160, 160), (166, 206, 227), (178, 223, 138), (251, 154, 153), (202, 178, 214),
           (253, 191, 111), (255, 255, 153), (141, 211, 199), (190, 186, 218), (128, 177, 211), (217, 217, 217))


@functools.lru_cache(maxsize=16)
def font(size: int, bold: bool = False) -> ImageFont.FreeTypeFont:
    """DejaVu Sans at ``size`` px (shipped with matplotlib, a dependency: no system font needed)."""
    import matplotlib

    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    return ImageFont.truetype(os.path.join(matplotlib.get_data_path(), "fonts", "ttf", name), size)


def prop_colour(index: int) -> tuple[int, int, int]:
    return PALETTE[index % len(PALETTE)]


def _group_label(members: Sequence[str]) -> str:
    if all(len(m) == 1 for m in members):
        return "".join(members)  # the grid's "ab"
    return "/".join(m[:2] for m in members)


def cell_label(code: int, propositions: Sequence[str], groups: Sequence[Sequence[str]]) -> str:
    """The text of a cell: its proposition, the group's members for an uncertain cell, ``""`` if empty."""
    if code == EMPTY:
        return ""
    if code <= -2:
        return _group_label(groups[-2 - code])
    return propositions[code]


def _fit(draw: ImageDraw.ImageDraw, text: str, width: int, size: int) -> ImageFont.FreeTypeFont:
    """The largest font <= size at which ``text`` fits ``width`` px."""
    while size > 7 and draw.textlength(text, font=font(size, bold=True)) > width:
        size -= 1
    return font(size, bold=True)


def draw_grid(event_map, propositions: Sequence[str], groups: Sequence[Sequence[str]], agent: tuple[int, int],
              trail: Sequence[tuple[int, int]] = (), truth=None, cell: int = 48,
              cell_height: int | None = None) -> np.ndarray:
    """uint8 ``[rows * cell_height, cols * cell, 3]``: the map, each cell's proposition (letter and colour),
    the trail (a line through the visited cells' centres, newer segments darker) and the agent (a dark
    ring round its cell's label). ``cell_height`` defaults to ``cell`` (square cells)."""
    event_map = np.asarray(event_map)
    rows, cols = event_map.shape
    ch = cell_height or cell
    img = Image.new("RGB", (cols * cell, rows * ch), EMPTY_COLOUR)
    d = ImageDraw.Draw(img)
    boxes = {}
    for r in range(rows):
        for c in range(cols):
            code = int(event_map[r, c])
            box = boxes[r, c] = (c * cell, r * ch, (c + 1) * cell - 1, (r + 1) * ch - 1)
            colour = EMPTY_COLOUR if code == EMPTY else GROUP_COLOUR if code <= -2 else prop_colour(code)
            d.rectangle(box, fill=colour, outline=GRID_LINE)
    centre = lambda rc: (rc[1] * cell + cell / 2, rc[0] * ch + ch / 2)  # noqa: E731
    n = len(trail)
    for i in range(1, n):  # the trail under the labels
        (r0, c0), (r1, c1) = trail[i - 1], trail[i]
        if abs(r0 - r1) + abs(c0 - c1) != 1:  # a stay, or a wrap round the torus: no segment
            continue
        shade = 0.35 + 0.65 * i / n  # newer segments darker
        colour = tuple(int(255 - (255 - v) * shade) for v in TRAIL_COLOUR)
        d.line([centre(trail[i - 1]), centre(trail[i])], fill=colour, width=max(2, cell // 12))
    for rc in set(map(tuple, trail)):
        x, y = centre(rc)
        d.ellipse((x - 3, y - 3, x + 3, y + 3), fill=TRAIL_COLOUR)
    for (r, c), box in boxes.items():
        code = int(event_map[r, c])
        label = cell_label(code, propositions, groups)
        if label:
            f = _fit(d, label, cell - 6, int(min(cell, ch) * 0.5))
            d.text((box[0] + cell / 2, box[1] + ch / 2), label, fill=(40, 40, 40), font=f, anchor="mm")
        if code <= -2 and truth is not None:  # the episode's true event, small, bottom right
            true = "=" + propositions[int(truth[-2 - code])][:2]
            d.text((box[2] - 2, box[3] - 1), true, fill=(120, 60, 0), font=font(max(8, ch // 5)), anchor="rd")
    x, y = centre(agent)  # the agent: a thick ring round its cell's label
    rad = min(cell, ch) * 0.45
    d.ellipse((x - rad, y - rad, x + rad, y + rad), outline=AGENT_COLOUR, width=max(3, min(cell, ch) // 14))
    return np.asarray(img, dtype=np.uint8)


def ansi_grid(event_map, propositions: Sequence[str], groups: Sequence[Sequence[str]], agent: tuple[int, int],
              trail: Sequence[tuple[int, int]] = (), truth=None) -> str:
    """A text map, one line per row, 3 characters per cell: a marker (``@`` the agent, ``*`` visited,
    space) and the cell's label (``.`` empty, ``c``, ``ab``; long names cut to 2 characters), then a legend.
    The agent's marker is at column ``3 * col`` of line ``row``."""
    event_map = np.asarray(event_map)
    rows, cols = event_map.shape
    visited = set(map(tuple, trail))
    lines = []
    for r in range(rows):
        line = ""
        for c in range(cols):
            label = cell_label(int(event_map[r, c]), propositions, groups)[:2] or "."
            marker = "@" if (r, c) == tuple(agent) else "*" if (r, c) in visited else " "
            line += f"{marker}{label:<2}"
        lines.append(line.rstrip())
    legend = "@ agent, * visited"
    if truth is not None:
        legend += "".join(f", {_group_label(g)} = {propositions[int(t)]} this episode" for g, t in zip(groups, truth))
    return "\n".join(lines + [legend]) + "\n"
