"""The front end written with numpy the fast way, for timing beside iic_bench.

rfft2 per 449 x 449 sub-image, float64 accumulation of |F|^2 and of the mean.
usage: python3 frontend_numpy.py [--frames 5] [--rfft|--fft] [--subimage S]
       python3 frontend_numpy.py --from FOLDER   (16-bit TIFF frames read with
                                                  PIL, reading included in the time)
"""
import argparse
import os
import time

import numpy as np

p = argparse.ArgumentParser()
p.add_argument("--frames", type=int, default=5)
p.add_argument("--rows", type=int, default=3000)
p.add_argument("--cols", type=int, default=4000)
p.add_argument("--subimage", type=int, default=449)
p.add_argument("--fft", action="store_true", help="full complex fft2 instead of rfft2")
p.add_argument("--from", dest="folder", help="read the frames from this folder's TIFF files (natural order)")
a = p.parse_args()
S = a.subimage
f = np.fft.fft2 if a.fft else np.fft.rfft2
sum_p = np.zeros((S, S) if a.fft else (S, S // 2 + 1))
sum_i = np.zeros((S, S))


def add(frame):
    global sum_i, sum_p
    ty, tx = frame.shape[0] // S, frame.shape[1] // S
    tiles = frame[: ty * S, : tx * S].reshape(ty, S, tx, S).swapaxes(1, 2).reshape(-1, S, S)
    for t in tiles:
        sum_i += t
        sum_p += np.abs(f(t)) ** 2


times = []
if a.folder:
    from PIL import Image  # Debian's python3-pil

    names = sorted(os.listdir(a.folder), key=lambda n: [int(s) if s.isdigit() else s for s in __import__("re").split(r"(\d+)", n)])
    for name in names:
        t0 = time.perf_counter()
        add(np.asarray(Image.open(os.path.join(a.folder, name)), dtype=np.float64))
        times.append(time.perf_counter() - t0)
    where = f"from {len(names)} files"
else:
    rng = np.random.default_rng(0)
    frame = rng.uniform(0, 4095, (a.rows, a.cols))
    for k in range(a.frames + 1):
        t0 = time.perf_counter()
        add(frame)
        if k:
            times.append(time.perf_counter() - t0)
    where = f"{a.cols}x{a.rows} in memory"
m = float(np.median(times))
print(f"numpy {'fft2' if a.fft else 'rfft2'} front end {where} S={S}: median {m:.3f} s/frame = {1/m:.2f} frames/s")
