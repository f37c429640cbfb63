"""The side panel of an episode video: the task, the belief's branches with their weights as bars, the
detector and the last query's reading, the episode's outcome. Drawn with PIL from a :class:`PanelInfo`
(plain text and numbers: :mod:`laqbl_rl.render.video` fills it from the env stack's tensordict).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PIL import Image, ImageDraw

from .draw import font

__all__ = ["PanelInfo", "draw_banner", "draw_panel", "wrap"]

BG = (252, 252, 250)
INK = (35, 35, 40)
MUTED = (110, 110, 115)
BAR = (70, 110, 210)
BAR_BG = (225, 228, 236)
QUERY_COLOUR = (200, 30, 30)
TRUTH_COLOUR = (20, 140, 60)


@dataclass
class PanelInfo:
    """What one frame's panel shows.

    ``branches``: (formula text, belief weight, is psi_truth) per support formula, heaviest first.
    ``banner``: this step's event (``"QUERY"``, ``"query step: no query"``, ``"move: up"``, ...);
    ``queried``: the detector reached the belief this step (the banner is red); ``reading``: the
    detector output of the last query (``"a 0.95  b 0.05"``), with ``reading_step`` its step.
    """

    title: str
    step: int
    max_steps: int
    task: str
    detector: str
    branches: list[tuple[str, float, bool]] = field(default_factory=list)
    banner: str = ""
    queried: bool = False
    reading: str = ""
    reading_step: int | None = None
    outcome: str = ""
    return_so_far: float = 0.0


def wrap(draw: ImageDraw.ImageDraw, text: str, width: int, f) -> list[str]:
    """Greedy wrap of ``text`` at spaces into lines of at most ``width`` px (a word longer than a line
    is cut)."""
    lines, line = [], ""
    for word in text.split(" "):
        trial = word if not line else f"{line} {word}"
        if draw.textlength(trial, font=f) <= width:
            line = trial
            continue
        if line:
            lines.append(line)
        while draw.textlength(word, font=f) > width and len(word) > 1:  # cut an over-long word
            k = len(word)
            while k > 1 and draw.textlength(word[:k], font=f) > width:
                k -= 1
            lines.append(word[:k])
            word = word[k:]
        line = word
    if line:
        lines.append(line)
    return lines


def draw_panel(info: PanelInfo, width: int, height: int) -> np.ndarray:
    """uint8 ``[height, width, 3]``: the panel. Branches that do not fit are summarised (``+ n more``)."""
    img = Image.new("RGB", (width, height), BG)
    d = ImageDraw.Draw(img)
    pad, x = 10, 10
    inner = width - 2 * pad
    small, normal, bold = font(12), font(13), font(14, bold=True)
    y = pad
    d.text((x, y), info.title, fill=INK, font=bold)
    y += 20
    d.text((x, y), f"step {info.step}/{info.max_steps}   return {info.return_so_far:.2f}", fill=MUTED, font=small)
    y += 18
    d.text((x, y), "detector: " + info.detector, fill=INK, font=normal)
    y += 18
    if info.reading:
        colour = QUERY_COLOUR if info.queried else MUTED
        d.text((x, y), f"last query (step {info.reading_step}): {info.reading}", fill=colour, font=normal)
    else:
        d.text((x, y), "last query: none yet", fill=MUTED, font=normal)
    y += 24
    d.text((x, y), "task", fill=MUTED, font=small)
    y += 15
    for line in wrap(d, info.task, inner, normal):
        d.text((x, y), line, fill=INK, font=normal)
        y += 16
    y += 8
    d.text((x, y), f"belief: {len(info.branches)} branch{'es' if len(info.branches) != 1 else ''}", fill=MUTED,
           font=small)
    y += 16
    bottom = height - pad - (22 if info.outcome else 0)
    for n, (text, weight, is_truth) in enumerate(info.branches):
        lines = wrap(d, text, inner - 8, small)
        need = 14 + 14 * len(lines) + 6
        if y + need > bottom:
            d.text((x, y), f"+ {len(info.branches) - n} more", fill=MUTED, font=small)
            break
        bar_w = inner - 110
        d.rectangle((x, y + 2, x + bar_w, y + 11), fill=BAR_BG)
        d.rectangle((x, y + 2, x + round(bar_w * weight), y + 11), fill=BAR)
        d.text((x + bar_w + 6, y), f"{weight:.3f}", fill=INK, font=small)
        if is_truth:  # the hidden truth psi_truth (the viewer sees it; the agent does not)
            d.text((x + inner, y), "truth", fill=TRUTH_COLOUR, font=small, anchor="ra")
        y += 14
        for line in lines:
            d.text((x + 8, y), line, fill=TRUTH_COLOUR if is_truth else INK, font=small)
            y += 14
        y += 6
    if info.outcome:
        d.text((x, height - pad - 18), info.outcome, fill=INK, font=bold)
    return np.asarray(img, dtype=np.uint8)


def draw_banner(text: str, width: int, height: int, alert: bool) -> np.ndarray:
    """uint8 ``[height, width, 3]``: a strip above the map with this step's event (red for a query)."""
    img = Image.new("RGB", (width, height), QUERY_COLOUR if alert else BG)
    d = ImageDraw.Draw(img)
    colour = (255, 255, 255) if alert else INK
    d.text((width / 2, height / 2), text, fill=colour, font=font(max(10, height // 2), bold=True), anchor="mm")
    return np.asarray(img, dtype=np.uint8)
