"""Save the pipe-inspection env's hand-camera views of all 24 cells as one PNG (docs/pipe_mosaic.png).

    .venv/bin/python scripts/pipe_mosaic.py [--out docs/pipe_mosaic.png] [--scale 2] [--no-overview]

Left to right: an overview of the scene (the Panda at the start cell, arm visible), the 6x4 mosaic of the
80x60 hand-camera images with the gauge reading normal, and the same with it abnormal. Cell (row, col) sits
at the same place in the mosaic as on the panel, so the mosaics read as the panel seen through the camera,
one cell at a time; only the gauge cell (row 1, col 2; outlined) differs between the two. The images are
exactly the observations of ``PipeLTLEnv`` (``render_cell_table``), upscaled by ``--scale`` (nearest).
Needs the [pipe] extra and a Vulkan driver (``make setup-pipe``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from laqbl_rl.envs.pipe import GAUGE_CELL, GRID_COLS, GRID_ROWS, IMAGE_HEIGHT, IMAGE_WIDTH, START_CELL

GAP = 2  # pixels between cells (at the output scale)
TITLE = 22
BG = (255, 255, 255)


def mosaic(images: np.ndarray, scale: int) -> Image.Image:
    """images uint8 [24, 3, 60, 80] -> one PIL image of the 6x4 grid with gaps; the gauge cell outlined."""
    h, w = IMAGE_HEIGHT * scale, IMAGE_WIDTH * scale
    out = Image.new("RGB", (GRID_COLS * w + (GRID_COLS - 1) * GAP, GRID_ROWS * h + (GRID_ROWS - 1) * GAP), BG)
    for k in range(GRID_ROWS * GRID_COLS):
        r, c = divmod(k, GRID_COLS)
        tile = Image.fromarray(np.ascontiguousarray(images[k].transpose(1, 2, 0))).resize((w, h), Image.NEAREST)
        out.paste(tile, (c * (w + GAP), r * (h + GAP)))
    draw = ImageDraw.Draw(out)
    for (r, c), colour in ((GAUGE_CELL, (255, 200, 0)), (START_CELL, (0, 160, 255))):
        x0, y0 = c * (w + GAP), r * (h + GAP)
        draw.rectangle([x0, y0, x0 + w - 1, y0 + h - 1], outline=colour, width=2)
    return out


def titled(img: Image.Image, text: str) -> Image.Image:
    out = Image.new("RGB", (img.width, img.height + TITLE), BG)
    out.paste(img, (0, TITLE))
    ImageDraw.Draw(out).text((4, 5), text, fill=(0, 0, 0))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="docs/pipe_mosaic.png")
    p.add_argument("--scale", type=int, default=2, help="upscaling of the 80x60 images (nearest neighbour)")
    p.add_argument("--no-overview", action="store_true", help="leave out the overview of the scene")
    args = p.parse_args(argv)

    from laqbl_rl.envs import pipe, pipe_render

    table = pipe.render_cell_table().numpy()  # [2, 24, 3, 60, 80]: the env's observations
    panels = []
    if not args.no_overview:
        scene = pipe_render._shared_scene({})
        scene.set_gauge(False)
        scene.move_to_cell(*START_CELL)
        overview = Image.fromarray(scene.render_overview())
        height = GRID_ROWS * IMAGE_HEIGHT * args.scale + (GRID_ROWS - 1) * GAP
        overview = overview.resize((round(overview.width * height / overview.height), height), Image.BILINEAR)
        panels.append(titled(overview, "Panda + hand camera, pipe panel (arm at the start cell)"))
    panels.append(titled(mosaic(table[0], args.scale), "hand camera, 24 cells: gauge NORMAL (yellow: gauge cell, "
                                                          "blue: start)"))
    panels.append(titled(mosaic(table[1], args.scale), "hand camera, 24 cells: gauge ABNORMAL"))
    sep = 12
    out = Image.new("RGB", (sum(pn.width for pn in panels) + sep * (len(panels) - 1), max(pn.height for pn in panels)),
                    BG)
    x = 0
    for pn in panels:
        out.paste(pn, (x, 0))
        x += pn.width + sep
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    out.save(path, optimize=True)
    print(f"wrote {path} ({out.width}x{out.height}, {path.stat().st_size / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
