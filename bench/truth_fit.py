"""How well the truth, DIP and HIO explain each estimate of a quality run.

usage: /usr/bin/python3 bench/truth_fit.py QUALITY_OUT [QUALITY_OUT ...]

QUALITY_OUT: a bench/quality.sh output folder (data/CASE/truth.tiff and
runs/CASE/{conditioned,mask,recon_dip,recon_hio}.tiff). For every run the
relative data error of the truth's, DIP's and HIO's autocorrelations against
the conditioned estimate, each scaled on by least squares over the lags the
loss sees: sqrt(sum_w (s p - m)^2 / sum_w m^2). Per level the medians, and
on how many runs the truth explains the estimate better than DIP's result:
where it does on every run, the DIP stops short of the fit the data allow
(docs/quality.md, "How well the results fit"). Bench-only: python3-numpy
and python3-pil.
"""
import glob
import os
import statistics
import sys

import numpy as np
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fit_residual import autocorrelation, centred_crop  # noqa: E402


def read(path):
    return np.asarray(Image.open(path), dtype=float)


def data_error(image, target, w):
    pred = centred_crop(autocorrelation(image), *target.shape)
    pp, pm, mm = (w * pred * pred).sum(), (w * pred * target).sum(), (w * target * target).sum()
    s = max(0.0, pm / pp) if pp > 0 else 0.0
    d = s * pred - target
    return float(np.sqrt((w * d * d).sum() / mm))


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    per_level = {}
    for out in sys.argv[1:]:
        for run in sorted(glob.glob(os.path.join(out, "runs", "*", "summary.json"))):
            d = os.path.dirname(run)
            case = os.path.basename(d)
            truth = os.path.join(out, "data", case, "truth.tiff")
            if not os.path.exists(truth):
                continue
            target, w = read(os.path.join(d, "conditioned.tiff")), read(os.path.join(d, "mask.tiff"))
            row = [data_error(read(truth), target, w)]
            for m in ("dip", "hio"):
                f = os.path.join(d, f"recon_{m}.tiff")
                row.append(data_error(read(f), target, w) if os.path.exists(f) else float("nan"))
            per_level.setdefault(case.split(".")[1], []).append(row)
    print("| level | runs | truth | DIP | HIO | truth better than DIP |")
    print("|---|---|---|---|---|---|")
    order = ["clean", "r256", "r32", "r8", "photon", "short"]  # bench/quality.sh's levels, as its tables
    for level in sorted(per_level, key=lambda l: (order.index(l) if l in order else len(order), l)):
        rows = per_level[level]
        med = [statistics.median(r[i] for r in rows) for i in range(3)]
        better = sum(r[0] < r[1] for r in rows)
        print(f"| {level} | {len(rows)} | {med[0]:.3f} | {med[1]:.3f} | {med[2]:.3f} | {better} of {len(rows)} |")


if __name__ == "__main__":
    main()
