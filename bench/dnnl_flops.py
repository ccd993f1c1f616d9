#!/usr/bin/env python3
"""oneDNN's time and arithmetic rate per primitive kind, from its verbose log.

  DNNL_VERBOSE=1 build/bin/iic_bench dip --size 64 --iters 60 --threads 1 \
      --kernels iic --pairs 1 > LOG
  python3 bench/dnnl_flops.py LOG 60        # 60: the steps in the log

Sums each executed primitive's milliseconds (the log's last field) and, for
convolutions and transposed convolutions, its multiply-adds from the shape
it prints (mb * ic * oc * kh * kw per output pixel of a convolution, per
input pixel of a transposed one, over the groups); prints per step the
milliseconds, the multiply-adds and the GFLOPS (2 per multiply-add), by
kind and pass, and the convolutions' total. Compare the rate with
`iic_bench fma-peak` (one core's float32 peak).
"""
import collections
import re
import sys


def shape_value(desc, key):
    m = re.search(r"(?<![a-z])" + key + r"(\d+)", desc)
    return int(m.group(1)) if m else None


def multiply_adds(kind, desc):
    v = lambda k: shape_value(desc, k)
    groups = v("g") or 1
    pixels = v("oh") * v("ow") if kind == "convolution" else v("ih") * v("iw")
    return v("mb") * v("ic") * v("oc") * v("kh") * v("kw") * pixels / groups


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    steps = int(sys.argv[2])
    ms, macs = collections.defaultdict(float), collections.defaultdict(float)
    for line in open(sys.argv[1]):
        if not line.startswith("onednn_verbose,exec"):
            continue
        f = line.strip().split(",")
        kind, pass_ = f[3], f[5]
        key = f"{kind}:{pass_}"
        ms[key] += float(f[-1])
        if kind in ("convolution", "deconvolution"):
            macs[key] += multiply_adds(kind, f[-2])
    for k in sorted(ms):
        m = macs.get(k, 0.0)
        rate = f"{2 * m / ms[k] / 1e6:7.1f} GFLOPS" if m else ""
        print(f"{k:36s} {ms[k] / steps:7.3f} ms/step {m / steps / 1e6:8.1f} M multiply-adds/step {rate}")
    conv_ms = sum(v for k, v in ms.items() if k in macs)
    total = sum(macs.values())
    if conv_ms > 0:
        print(f"convolutions: {conv_ms / steps:.2f} ms/step, {2 * total / steps / 1e9:.3f} GFLOP/step, "
              f"{2 * total / conv_ms / 1e6:.1f} GFLOPS")


if __name__ == "__main__":
    main()
