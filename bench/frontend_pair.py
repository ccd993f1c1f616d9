#!/usr/bin/env python3
"""Two front-end runs next to each other, many times: their ratio, paired.

This machine's speed wanders by 10-20 % from one run to the next (a shared
VM), more than the differences worth measuring; two runs made right after
each other see nearly the same machine, so the ratio of each pair, and its
median over many pairs, is steadier than a ratio of medians.

A and B are each KIND:BINARY:
  mem:IIC_BENCH   iic_bench frontend --whole-pass over FRAMES distinct 16-bit
                  frames in memory (one pass from a fresh front end, as iic
                  autocorr times a file)
  f64:IIC_BENCH   iic_bench frontend, double frames, the median frame
  disk:IIC        iic autocorr --frames STACK (frames_per_second, summary.json)

usage: bench/frontend_pair.py A B [--pairs 41] [--subimage 448]
       [--stack /tmp/fdisk/stack.tif] [--frames 8]
prints both medians (frames/s) and B / A: the median of the pairs' ratios,
its quartiles and a 90 % bootstrap interval of the median. The order within
a pair alternates. The stack: bench/frontend_disk.py writes it.
"""
import argparse
import json
import os
import random
import re
import statistics
import subprocess
import sys
import tempfile


def rate(spec, a, out):
    kind, binary = spec.split(":", 1)
    if kind in ("mem", "f64"):
        cmd = [binary, "frontend", "--frames", str(a.frames), "--subimage", str(a.subimage)]
        if kind == "mem":
            cmd += ["--type", "u16", "--whole-pass", "--distinct", str(a.frames)]
        text = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
        return float(re.search(r"= ([0-9.]+) frames/s", text).group(1))
    if kind == "disk":
        subprocess.run([binary, "autocorr", "--frames", a.stack, "--subimage", str(a.subimage), "--quiet", "--out", out],
                       capture_output=True, check=True)
        with open(os.path.join(out, "summary.json")) as f:
            return json.load(f)["frames_per_second"]
    sys.exit(f"unknown kind '{kind}' in {spec} (expected mem, f64 or disk)")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--pairs", type=int, default=41)
    p.add_argument("--subimage", type=int, default=448)
    p.add_argument("--stack", default="/tmp/fdisk/stack.tif")
    p.add_argument("--frames", type=int, default=8)
    a = p.parse_args()
    xs, ys, ratios = [], [], []
    with tempfile.TemporaryDirectory() as out:
        for i in range(a.pairs):
            if i % 2:
                y = rate(a.b, a, out)
                x = rate(a.a, a, out)
            else:
                x = rate(a.a, a, out)
                y = rate(a.b, a, out)
            xs.append(x), ys.append(y), ratios.append(y / x)
    rng = random.Random(1)
    medians = sorted(statistics.median(rng.choices(ratios, k=len(ratios))) for _ in range(2000))
    q = statistics.quantiles(ratios, n=4)
    print(f"A {a.a}: {statistics.median(xs):.2f} frames/s; B {a.b}: {statistics.median(ys):.2f} frames/s; "
          f"B / A {statistics.median(ratios):.3f} (quartiles {q[0]:.3f}-{q[2]:.3f}, 90 % interval of the median "
          f"{medians[100]:.3f}-{medians[1900]:.3f}), {a.pairs} pairs at S = {a.subimage}")


if __name__ == "__main__":
    main()
