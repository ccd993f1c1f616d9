"""What one of LibTorch's intra-op parallel regions costs on this machine.

usage: /usr/bin/python3 bench/parallel_overhead.py [--ops 2000]

Times an in-place elementwise add (x += y, float32), each op on its own,
at 1 and at 2 threads, for arrays of 16 K to 1 M values; medians. Below
LibTorch's grain (32768 values) nothing is split; above it each op is one
parallel region (a fork and a join of the OpenMP team), and what the two
threads take beyond half of the one-thread time is that region's cost.
A 64 x 64 DIP step has a few hundred such regions (docs/benchmarks.md:
why it gains little from a second thread). Needs Debian's python3-torch
(the same LibTorch as iic's).
"""
import argparse
import statistics
import time

import torch

p = argparse.ArgumentParser()
p.add_argument("--ops", type=int, default=2000)
a = p.parse_args()


def per_op(x, y, threads):
    """Median microseconds of one op at `threads` threads."""
    torch.set_num_threads(threads)
    for _ in range(100):
        x.add_(y)
    times = []
    for _ in range(a.ops):
        t0 = time.perf_counter()
        x.add_(y)
        times.append((time.perf_counter() - t0) * 1e6)
    return statistics.median(times)


print("| values | 1 thread (us) | 2 threads (us) | the region's cost: 2 threads less half of 1 (us) |")
print("|---|---|---|---|")
for n in (16384, 65536, 200000, 1000000):
    x, y = torch.rand(n), torch.rand(n)
    one, two = per_op(x, y, 1), per_op(x, y, 2)
    print("| %d | %.1f | %.1f | %s |" % (n, one, two, "%.1f" % (two - one / 2) if n > 32768 else "(not split)"))
