"""A dependency-free learning-curve plot: RGB raster, lines, a 5x7 digit font, PNG via zlib.

Debian's python3-matplotlib is not installed on the build machines, so the trainer draws its own
chart: axes with min/max tick labels, one polyline per series, a colour legend swatch per series.
"""
from __future__ import annotations

import struct
import zlib

import numpy as np

# 5x7 glyphs for the characters tick labels need.
_FONT = {
    "0": ["01110", "10001", "10011", "10101", "11001", "10001", "01110"],
    "1": ["00100", "01100", "00100", "00100", "00100", "00100", "01110"],
    "2": ["01110", "10001", "00001", "00010", "00100", "01000", "11111"],
    "3": ["11110", "00001", "00001", "01110", "00001", "00001", "11110"],
    "4": ["00010", "00110", "01010", "10010", "11111", "00010", "00010"],
    "5": ["11111", "10000", "11110", "00001", "00001", "10001", "01110"],
    "6": ["00110", "01000", "10000", "11110", "10001", "10001", "01110"],
    "7": ["11111", "00001", "00010", "00100", "01000", "01000", "01000"],
    "8": ["01110", "10001", "10001", "01110", "10001", "10001", "01110"],
    "9": ["01110", "10001", "10001", "01111", "00001", "00010", "01100"],
    ".": ["00000", "00000", "00000", "00000", "00000", "01100", "01100"],
    "-": ["00000", "00000", "00000", "11111", "00000", "00000", "00000"],
    " ": ["00000"] * 7,
}
for _c, _rows in {
    "a": ["00000", "00000", "01110", "00001", "01111", "10001", "01111"],
    "b": ["10000", "10000", "10110", "11001", "10001", "10001", "11110"],
    "d": ["00001", "00001", "01101", "10011", "10001", "10001", "01111"],
    "g": ["00000", "00000", "01111", "10001", "01111", "00001", "01110"],
    "k": ["10000", "10000", "10010", "10100", "11000", "10100", "10010"],
    "m": ["00000", "00000", "11010", "10101", "10101", "10001", "10001"],
    "w": ["00000", "00000", "10001", "10001", "10101", "10101", "01010"],
    "c": ["00000", "00000", "01110", "10000", "10000", "10001", "01110"],
    "e": ["00000", "00000", "01110", "10001", "11111", "10000", "01110"],
    "h": ["10000", "10000", "10110", "11001", "10001", "10001", "10001"],
    "i": ["00100", "00000", "01100", "00100", "00100", "00100", "01110"],
    "l": ["01100", "00100", "00100", "00100", "00100", "00100", "01110"],
    "n": ["00000", "00000", "10110", "11001", "10001", "10001", "10001"],
    "o": ["00000", "00000", "01110", "10001", "10001", "10001", "01110"],
    "p": ["00000", "00000", "11110", "10001", "11110", "10000", "10000"],
    "r": ["00000", "00000", "10110", "11001", "10000", "10000", "10000"],
    "s": ["00000", "00000", "01111", "10000", "01110", "00001", "11110"],
    "t": ["01000", "01000", "11100", "01000", "01000", "01001", "00110"],
    "u": ["00000", "00000", "10001", "10001", "10001", "10011", "01101"],
    "v": ["00000", "00000", "10001", "10001", "10001", "01010", "00100"],
    "y": ["00000", "00000", "10001", "10001", "01111", "00001", "01110"],
    "/": ["00001", "00010", "00010", "00100", "01000", "01000", "10000"],
    "_": ["00000", "00000", "00000", "00000", "00000", "00000", "11111"],
}.items():
    _FONT[_c] = _rows

COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)]


def write_png(path: str, rgb: np.ndarray) -> None:
    """rgb: (h, w, 3) uint8."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\0" + rgb[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def _text(img, x, y, s, colour=(0, 0, 0)):
    for ch in s:
        glyph = _FONT.get(ch, _FONT[" "])
        for r, row in enumerate(glyph):
            for c, bit in enumerate(row):
                if bit == "1" and 0 <= y + r < img.shape[0] and 0 <= x + c < img.shape[1]:
                    img[y + r, x + c] = colour
        x += 6


def _line(img, x0, y0, x1, y1, colour):
    n = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
    xs = np.linspace(x0, x1, n).round().astype(int)
    ys = np.linspace(y0, y1, n).round().astype(int)
    ok = (xs >= 0) & (xs < img.shape[1]) & (ys >= 0) & (ys < img.shape[0])
    img[ys[ok], xs[ok]] = colour
    ok2 = ok & (ys + 1 < img.shape[0])
    img[ys[ok2] + 1, xs[ok2]] = colour  # 2 px thick


def plot_curves(path: str, panels, width: int = 800, height: int = 360) -> None:
    """panels: list of (title, {series name: [y per epoch]}) drawn side by side."""
    img = np.full((height, width, 3), 255, np.uint8)
    pw = width // len(panels)
    for p, (title, series) in enumerate(panels):
        x0, x1 = p * pw + 50, (p + 1) * pw - 15
        y0, y1 = 30, height - 40  # top, bottom of the plot area
        img[y0:y1 + 1, x0] = 0
        img[y1, x0:x1 + 1] = 0
        _text(img, x0, 10, title)
        vals = [v for ys in series.values() for v in ys if v == v]
        if not vals:
            continue
        lo, hi = min(vals), max(vals)
        if hi - lo < 1e-9:
            lo, hi = lo - 0.5, hi + 0.5
        n = max(len(ys) for ys in series.values())
        _text(img, x0 - 46, y0, "%.3f" % hi)
        _text(img, x0 - 46, y1 - 7, "%.3f" % lo)
        _text(img, x0, y1 + 8, "1")
        _text(img, x1 - 6 * len(str(n)), y1 + 8, str(n))
        _text(img, (x0 + x1) // 2 - 15, y1 + 22, "epoch")
        for s, (name, ys) in enumerate(series.items()):
            colour = COLOURS[s % len(COLOURS)]
            pts = [(x0 + (x1 - x0) * (i / max(1, n - 1)), y1 - (y1 - y0) * ((v - lo) / (hi - lo)))
                   for i, v in enumerate(ys)]
            for a, b in zip(pts, pts[1:]):
                _line(img, a[0], a[1], b[0], b[1], colour)
            if len(pts) == 1:
                _line(img, pts[0][0] - 2, pts[0][1], pts[0][0] + 2, pts[0][1], colour)
            lx, ly = x0 + 10, y0 + 5 + 12 * s
            img[ly:ly + 7, lx:lx + 10] = colour
            _text(img, lx + 14, ly, name)
    write_png(path, img)


def plot_report(report_path: str, png_path: str) -> None:
    """Redraws the learning curves of a trainer report (models/*.json)."""
    import json
    h = json.load(open(report_path))["history"]
    plot_curves(png_path, [
        ("balanced loss", {"train": h["train_loss"], "val": h["val_loss"]}),
        ("accuracy", {"train bal": h["train_acc"], "val bal": h["val_balanced_acc"], "val": h["val_acc"]}),
    ])
