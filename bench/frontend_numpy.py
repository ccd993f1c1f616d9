"""The front end written with numpy the fast way, for timing beside iic_bench.

rfft2 per 449 x 449 sub-image, float64 accumulation of |F|^2 and of the mean.
usage: python3 frontend_numpy.py [--frames 5] [--rfft|--fft]
"""
import argparse
import time

import numpy as np

p = argparse.ArgumentParser()
p.add_argument("--frames", type=int, default=5)
p.add_argument("--rows", type=int, default=3000)
p.add_argument("--cols", type=int, default=4000)
p.add_argument("--subimage", type=int, default=449)
p.add_argument("--fft", action="store_true", help="full complex fft2 instead of rfft2")
a = p.parse_args()
S = a.subimage
rng = np.random.default_rng(0)
frame = rng.uniform(0, 4095, (a.rows, a.cols))
ty, tx = a.rows // S, a.cols // S
f = np.fft.fft2 if a.fft else np.fft.rfft2
sum_p = np.zeros((S, S) if a.fft else (S, S // 2 + 1))
sum_i = np.zeros((S, S))
times = []
for k in range(a.frames + 1):
    t0 = time.perf_counter()
    tiles = frame[: ty * S, : tx * S].reshape(ty, S, tx, S).swapaxes(1, 2).reshape(-1, S, S)
    for t in tiles:
        sum_i += t
        sum_p += np.abs(f(t)) ** 2
    if k:
        times.append(time.perf_counter() - t0)
m = float(np.median(times))
print(f"numpy {'fft2' if a.fft else 'rfft2'} front end {a.cols}x{a.rows} S={S}: median {m:.3f} s/frame = {1/m:.2f} frames/s")
