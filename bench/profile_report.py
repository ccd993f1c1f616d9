#!/usr/bin/env python3
"""Per-part profile of the DIP step from `iic_bench dip --profile TRACE.json`.

usage: python3 bench/profile_report.py TRACE.json ITERATIONS [UNPROFILED_MS]

Each event's self time (its duration less its children's, per thread) goes
to the part of the step it belongs to: the innermost iic:: kernel scope
around it (the convolutions' three passes, the reorders, the norms, the
pooling, the up-sampling, the SSIM blur, Adam), else an FFT of the
autocorrelation, else the innermost step scope (U-Net forward, the
autocorrelation, the loss, the backward pass's glue). Prints ms per step and
the share of each part. The profiler costs about the same per event, so a
part of many small ops (the backward's glue, the reorders) is inflated
most: given the step's time without the profiler (UNPROFILED_MS, iic_bench
dip's median), that cost, (profiled - unprofiled) / events per step, is
taken off each kernel per event (a kernel's own time is long against it),
and the rest of the step is the unprofiled time less the kernels.
"""
import json
import sys
from collections import defaultdict

KERNELS = {
    "iic::conv3x3 forward": "3x3 convolutions, forward",
    "iic::conv3x3 backward data": "3x3 convolutions, backward data",
    "iic::conv3x3 backward weights": "3x3 convolutions, backward weights",
    "iic::up2x2 forward": "up-sampling (2x2 transposed), forward",
    "iic::up2x2 backward data": "up-sampling, backward data",
    "iic::up2x2 backward weights": "up-sampling, backward weights",
    "iic::reorder": "layout reorders (oneDNN)",
    "iic::instance norm + LeakyReLU forward": "instance norm + LeakyReLU, forward",
    "iic::instance norm + LeakyReLU backward": "instance norm + LeakyReLU, backward",
    "iic::max-pool forward": "max-pool, forward",
    "iic::max-pool backward": "max-pool, backward",
    "iic::SSIM blur forward": "SSIM's Gaussian blur, forward",
    "iic::SSIM blur backward": "SSIM's Gaussian blur, backward",
    "iic::fitted SSIM forward": "the loss (scale fit and SSIM, one node), forward",
    "iic::fitted SSIM backward": "the loss (scale fit and SSIM, one node), backward",
    "iic::Adam step": "Adam",
    "iic::input noise": "input noise",
}
SCOPES = {
    "iic::U-Net forward": "U-Net forward, other (concat, 1x1 output, softplus, glue)",
    "iic::autocorrelation forward": "autocorrelation forward, other (scale fit)",
    "iic::loss forward": "loss forward, other (SSIM arithmetic, TV)",
    "iic::backward": "backward, other (autograd, the loss's and glue's gradients)",
}
FFT = "autocorrelation FFTs (forward and backward)"
OUTSIDE = "outside the step's scopes (held-out scoring, records, item())"


def part_of(chain):
    """chain: event names from the innermost outwards."""
    for name in chain:
        if name in KERNELS:
            return KERNELS[name]
        if "fft" in name.lower():
            return FFT
    for name in chain:
        if name in SCOPES:
            return SCOPES[name]
    return OUTSIDE


def main():
    path, iters = sys.argv[1], int(sys.argv[2])
    events = [e for e in json.load(open(path)) if isinstance(e, dict) and e.get("ph") == "X"]
    by_tid = defaultdict(list)
    for e in events:
        by_tid[e.get("tid")].append(e)
    totals = defaultdict(float)
    counts = defaultdict(int)
    selfs = []  # (name, part, self time in us)
    wall = 0.0
    for tid, evs in by_tid.items():
        evs.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack = []  # [event, children's time]
        start, end = evs[0]["ts"], max(e["ts"] + e["dur"] for e in evs)
        wall = max(wall, end - start)

        def close(item, chain):
            e, child = item
            selfs.append((e["name"], part_of([e["name"]] + chain), max(0.0, e["dur"] - child)))
            if stack:
                stack[-1][1] += e["dur"]

        for e in evs:
            while stack and stack[-1][0]["ts"] + stack[-1][0]["dur"] <= e["ts"]:
                item = stack.pop()
                close(item, [s[0]["name"] for s in reversed(stack)])
            stack.append([e, 0.0])
        while stack:
            item = stack.pop()
            close(item, [s[0]["name"] for s in reversed(stack)])
    # A preempted event (the host busy elsewhere) is not the step's cost:
    # self times over 10 x their op's median (+ 0.1 ms) are left out.
    by_name = defaultdict(list)
    for name, _, t in selfs:
        by_name[name].append(t)
    med = {n: sorted(v)[len(v) // 2] for n, v in by_name.items()}
    dropped = 0
    for name, part, t in selfs:
        counts[part] += 1
        if t > 10 * med[name] + 100:
            dropped += 1
            continue
        totals[part] += t
    total = sum(totals.values())
    unprofiled = float(sys.argv[3]) if len(sys.argv) > 3 else None
    events = sum(counts.values())
    per_event = max(0.0, (total / iters / 1e3 - unprofiled) / (events / iters)) if unprofiled else 0.0  # ms
    kernel_parts = set(KERNELS.values())
    ms = {p: us / 1e3 / iters for p, us in totals.items()}
    # A kernel's own time is long against the profiler's per-event cost:
    # taken off per event, it stands. The many small ops of the rest are
    # not (the cost is not the same for every op), so the rest is the
    # unprofiled step less the kernels, with its profiled parts for shape.
    kernels = {p: max(0.0, ms[p] - per_event * counts[p] / iters) for p in ms if p in kernel_parts}
    print("| part | ms per step | events per step |")
    print("|---|---|---|")
    for part, v in sorted(kernels.items(), key=lambda kv: -kv[1]):
        print(f"| {part} | {v:.2f} | {counts[part] / iters:.0f} |")
    step = unprofiled if unprofiled else total / iters / 1e3
    rest = step - sum(kernels.values())
    others = {p: v for p, v in ms.items() if p not in kernel_parts}
    print(f"| everything else: {', '.join(sorted(others))} | {rest:.2f} | "
          f"{sum(counts[p] for p in others) / iters:.0f} |")
    print(f"| the step{' (unprofiled)' if unprofiled else ''} | {step:.2f} | {events / iters:.0f} |")
    print("\nThe rest as profiled (each op with the profiler's cost in it):\n")
    print("| part | ms per step, profiled | events per step |\n|---|---|---|")
    for part, v in sorted(others.items(), key=lambda kv: -kv[1]):
        print(f"| {part} | {v:.2f} | {counts[part] / iters:.0f} |")
    print(f"\n(profiled: {total / 1e3 / iters:.2f} ms per step over {iters} iterations; "
          f"the profiler's cost taken off the kernels: {1e3 * per_event:.1f} us per event; "
          f"{dropped} preempted events left out)")

if __name__ == "__main__":
    main()
