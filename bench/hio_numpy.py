"""A plain numpy HIO (same grid and steps as iic's), for timing beside iic_bench hio.

usage: python3 hio_numpy.py [--size 64] [--iters 300]
"""
import argparse
import time

import numpy as np

p = argparse.ArgumentParser()
p.add_argument("--size", type=int, default=64)
p.add_argument("--iters", type=int, default=300)
a = p.parse_args()
N = a.size
P = 2 * N
rng = np.random.default_rng(0)
obj = np.zeros((N, N))
obj[N // 8 : N - N // 8, N // 4 : N // 4 + N // 8] = 1.0
obj[N // 8 : N // 8 + N // 8, N // 4 : N - N // 8] = 1.0
mag = np.abs(np.fft.rfft2(obj, s=(P, P)))
support = np.zeros((P, P), bool)
support[:N, :N] = True
g = np.where(support, rng.uniform(size=(P, P)), 0.0)
beta = 0.9
times = []
for it in range(a.iters):
    t0 = time.perf_counter()
    G = np.fft.rfft2(g)
    A = np.abs(G)
    G = np.where(A > 1e-300, G * (mag / np.maximum(A, 1e-300)), mag)
    gp = np.fft.irfft2(G, s=(P, P))
    ok = support & (gp >= 0)
    g = np.where(ok, gp, g - beta * gp)
    times.append(time.perf_counter() - t0)
m = float(np.median(times))
print(f"numpy hio N={N} (grid {P}): median {1e3*m:.3f} ms/iteration = {1/m:.0f} iterations/s")
