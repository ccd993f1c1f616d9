"""Which directions an autocorrelation estimate holds ridges in: each stroke of
an object gives its autocorrelation a ridge through the zero lag along the
stroke, so a character's strokes can be read off its estimate before any
reconstruction.

usage: /usr/bin/python3 bench/estimate_directions.py PNG_OR_TIFF [...] [--roi 0,0,127,127]
       [--inner 8] [--outer 30] [--montage OUT.png [--labels "A;B;..."]]

For each estimate: the median beyond 0.92 of the half-size is taken off
(the background, as conditioning does), and for every direction (0-175
degrees, 5 apart; 0 along +x, counted anticlockwise as seen on the image)
the mean of the lags from --inner to --outer lags out along it is printed
in units of the largest lag within 2 of the centre (the zero lag itself
is zeroed in the Metzler PNGs). --montage draws the estimates side by
side, each titled with its file name (or its --labels entry),
background-subtracted and stretched
alike (3x, clipped), so that faint ridges show (docs/real-data.md).
Bench-only: needs python3-numpy and python3-pil.
"""
import argparse
import os

import numpy as np
from PIL import Image, ImageDraw

DIRECTIONS = range(0, 180, 5)


def load(path, roi):
    a = np.asarray(Image.open(path), dtype=float)
    if a.ndim == 3:
        a = a[..., 0]
    if roi:
        x, y, w, h = roi
        a = a[y:y + h, x:x + w]
    n = min(a.shape) // 2 * 2 - 1  # odd and square around the centre
    r0, c0 = a.shape[0] // 2 - n // 2, a.shape[1] // 2 - n // 2
    a = a[r0:r0 + n, c0:c0 + n]
    c = n // 2
    yy, xx = np.mgrid[0:n, 0:n]
    radius = np.hypot(yy - c, xx - c)
    return a - np.median(a[radius > 0.92 * c]), radius


def profile(a, radius, inner, outer):
    c = a.shape[0] // 2
    peak = a[(radius > 0) & (radius <= 2)].max()
    out = []
    for deg in DIRECTIONS:
        t = np.deg2rad(deg)
        rs = np.arange(inner, outer, 0.5)
        ys = np.round(c - rs * np.sin(t)).astype(int)
        xs = np.round(c + rs * np.cos(t)).astype(int)
        out.append(a[ys, xs].mean() / peak)
    return out


def montage(images, names, path):
    tile, pad, head = 2 * images[0].shape[0], 6, 16
    img = Image.new("L", (len(images) * (tile + pad), tile + head), 255)
    draw = ImageDraw.Draw(img)
    for k, (a, name) in enumerate(zip(images, names)):
        v = np.clip(a / max(a.max(), 1e-12) * 255 * 3, 0, 255).astype(np.uint8)
        img.paste(Image.fromarray(v).resize((tile, tile), Image.NEAREST), (k * (tile + pad), head))
        draw.text((k * (tile + pad) + 2, 2), name[:tile // 6], fill=0)
    img.save(path)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("files", nargs="+")
    p.add_argument("--roi", type=lambda s: [int(v) for v in s.split(",")])
    p.add_argument("--inner", type=int, default=8)
    p.add_argument("--outer", type=int, default=30)
    p.add_argument("--montage")
    p.add_argument("--labels", help="titles for the montage, separated by ';'")
    a = p.parse_args()
    print("| estimate | " + " | ".join(str(d) for d in DIRECTIONS) + " |")
    print("|---|" + "---|" * len(DIRECTIONS))
    images = []
    for f in a.files:
        est, radius = load(f, a.roi)
        images.append(est)
        print(f"| {os.path.basename(f)} | " + " | ".join(f"{v:.2f}" for v in profile(est, radius, a.inner, a.outer)) + " |")
    if a.montage:
        names = a.labels.split(";") if a.labels else [os.path.splitext(os.path.basename(f))[0] for f in a.files]
        if len(names) != len(a.files):
            p.error(f"--labels: {len(names)} titles for {len(a.files)} estimates")
        montage(images, names, a.montage)


if __name__ == "__main__":
    main()
