"""Text on a video frame (Pillow): the run, the simulated time, the workspace margin and the active
disturbances in a box at the top left, and a legend of the drawn paths at the bottom."""

from __future__ import annotations

import numpy as np

from mmsim import DISTRIBUTION
from mmsim.errors import MmsimError

BOX_RGBA = (0, 0, 0, 150)
TEXT_RGB = (240, 240, 240)
OK_RGB = (110, 220, 110)  # margin of at least WARN_MARGIN_M
WARN_RGB = (255, 190, 60)
BAD_RGB = (255, 80, 60)  # outside the workspace
WARN_MARGIN_M = 0.02
COLOURS = (TEXT_RGB, OK_RGB, WARN_RGB, BAD_RGB)  # what a GIF's palette must hold


def pillow():
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError as err:
        raise MmsimError(f"video text needs Pillow: pip install '{DISTRIBUTION}[video]'") from err
    return Image, ImageDraw, ImageFont


class Overlay:
    """Draws the frame's text onto RGB images of one size (width, height) [px]; legend: (name, RGB 0-255) pairs."""

    def __init__(self, width: int, height: int, title: str, legend: tuple[tuple[str, tuple], ...]):
        Image, ImageDraw, ImageFont = pillow()
        self._Image, self._Draw = Image, ImageDraw
        self.size_px = max(10, round(height / 22))
        try:  # Pillow >= 10.1 scales its built-in font (FreeType); older or FreeType-less builds have one size
            self.font = ImageFont.load_default(size=self.size_px)
            self.small = ImageFont.load_default(size=max(9, round(0.8 * self.size_px)))
        except (TypeError, OSError):
            self.font = self.small = ImageFont.load_default()
        self.title = title
        self.legend = [(name, tuple(rgb)) for name, rgb in legend]
        self.pad = max(3, self.size_px // 3)
        self.line_h = round(1.3 * self.size_px)

    def draw(self, rgb: np.ndarray, t: float, margin_m: float, min_margin_m: float, active: tuple[str, ...]):
        """The image with the text on it, as a Pillow RGB image (rgb is not changed). t [s]; margin_m: the
        workspace margin now, min_margin_m: its minimum over the control ticks so far [m]; active: the names of
        the disturbance windows in force."""
        image = self._Image.fromarray(rgb)
        layer = self._Image.new("RGBA", image.size, (0, 0, 0, 0))
        d = self._Draw.Draw(layer)
        colour = OK_RGB if margin_m >= WARN_MARGIN_M else WARN_RGB if margin_m >= 0 else BAD_RGB
        lines = [(self.title, TEXT_RGB), (f"t = {t:6.2f} s", TEXT_RGB),
                 (f"workspace margin {1000 * margin_m:5.0f} mm (min {1000 * min_margin_m:.0f})", colour)]
        if active:
            lines.append(("disturbance: " + ", ".join(active), WARN_RGB))
        width = max(d.textlength(text, font=self.font) for text, _ in lines)
        p, h = self.pad, self.line_h
        d.rectangle((0, 0, width + 2 * p, len(lines) * h + 2 * p), fill=BOX_RGBA)
        for i, (text, fill) in enumerate(lines):
            d.text((p, p + i * h), text, font=self.font, fill=fill)
        if self.legend:
            x, y = p, image.size[1] - p - self.line_h
            for name, fill in self.legend:
                d.rectangle((x, y + h // 3, x + h // 2, y + h // 3 + h // 4), fill=fill)
                x += h // 2 + p
                d.text((x, y), name, font=self.small, fill=TEXT_RGB)
                x += d.textlength(name, font=self.small) + 3 * p
        image.paste(layer, (0, 0), layer)
        return image
