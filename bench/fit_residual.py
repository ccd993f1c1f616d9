"""What a reconstruction leaves unexplained near the zero lag.

usage: /usr/bin/python3 bench/fit_residual.py RUN_DIR [RUN_DIR ...] [--method hio|dip|auto|truth] [--reach K]

RUN_DIR: an `iic reconstruct` / `iic run` output folder (conditioned.tiff,
mask.tiff, recon_METHOD.tiff; truth.tiff for --method truth, a simulated
run's). The reconstruction's (or the truth's) autocorrelation is
scaled onto the conditioned estimate by least squares over the lags the
loss sees (the mask), and the residual (estimate - scaled prediction, in
units of the estimate's peak) is printed along the centre row and the
centre column, lags -K..K (the zero lag itself is masked: 0), with the
residual's RMS over all unmasked lags for scale. The truth's own residual
tells a property of the estimate (the truth leaves it too) from what a
reconstruction misses (docs/real-data.md: the excess next to the zero lag
that every reconstruction leaves is its missing fine detail; the truth
leaves noise there).
Bench-only: needs python3-numpy and python3-pil.
"""
import argparse
import os

import numpy as np
from PIL import Image


def autocorrelation(x):
    n, m = x.shape
    f = np.fft.fft2(x, (2 * n - 1, 2 * m - 1))
    return np.fft.fftshift(np.real(np.fft.ifft2(np.abs(f) ** 2)))


def centred_crop(a, rows, cols):
    """a's centred rows x cols, padded with zeros where a is smaller."""
    pr, pc = max(0, rows - a.shape[0]), max(0, cols - a.shape[1])
    a = np.pad(a, ((pr // 2, pr - pr // 2), (pc // 2, pc - pc // 2)))
    r0, c0 = a.shape[0] // 2 - rows // 2, a.shape[1] // 2 - cols // 2
    return a[r0:r0 + rows, c0:c0 + cols]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--method", default="hio")
    p.add_argument("--reach", type=int, default=6)
    a = p.parse_args()
    k = a.reach
    print(f"| run | residual RMS | centre row, lags -{k}..{k} | centre column, lags -{k}..{k} |")
    print("|---|---|---|---|")
    for run in a.runs:
        t = np.asarray(Image.open(os.path.join(run, "conditioned.tiff")), dtype=float)
        w = np.asarray(Image.open(os.path.join(run, "mask.tiff")), dtype=float) > 0
        name = "truth.tiff" if a.method == "truth" else f"recon_{a.method}.tiff"
        x = np.asarray(Image.open(os.path.join(run, name)), dtype=float)
        pred = centred_crop(autocorrelation(x), *t.shape)
        scale = (pred[w] * t[w]).sum() / max((pred[w] ** 2).sum(), 1e-300)
        r = (t - scale * pred) * w / t.max()
        c = t.shape[0] // 2
        row = " ".join(f"{v:+.2f}" for v in r[c, c - k:c + k + 1])
        col = " ".join(f"{v:+.2f}" for v in r[c - k:c + k + 1, c])
        rms = np.sqrt((r[w] ** 2).mean())
        print(f"| {os.path.basename(os.path.normpath(run))} | {rms:.3f} | {row} | {col} |")


if __name__ == "__main__":
    main()
