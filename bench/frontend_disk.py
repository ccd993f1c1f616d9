#!/usr/bin/env python3
"""The front end from files on disk against the same build in memory, and numpy.

Writes the frames once (16-bit, 3000 x 4000, 12-bit noise: a camera's), then,
side by side in one run and repeated (medians), per sub-image size:
  in memory   iic_bench frontend (double frames, and 16-bit frames: the median
              frame after a warm-up one; and --whole-pass: one pass from a
              fresh front end, its first frame included, as iic autocorr times
              a file, over one frame 8 times and over 8 distinct frames, as
              many as the files hold)
  from disk   iic autocorr on a multi-page TIFF and on a folder of TIFFs
              (frames/s from its summary.json: reading + decoding + transforms)
  numpy       bench/frontend_numpy.py --from FOLDER (PIL reads, rfft2)
and the peak RSS of iic autocorr on 8 frames and on a 200-frame BigTIFF
(over 4 GB). Needs /usr/bin/python3 with numpy and PIL (Debian's
python3-numpy, python3-pil) for the numpy column.

usage: bench/frontend_disk.py WORKDIR [--repeats 3] [--sizes 448 449]
       [--large 200] [--large-repeats 3] [--iic build/bin/iic] [--bench build/bin/iic_bench]
       [--baseline-bench OTHER/iic_bench] [--baseline-iic OTHER/iic]
       (WORKDIR needs about 5.5 GB; the frames are kept for reruns)
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def run(cmd, **kw):
    """Runs cmd; returns (stdout, peak RSS of the child in MB, seconds)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)
    out = p.stdout.read()
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{out}")
    return out, usage.ru_maxrss / 1024.0, time.perf_counter() - t0


# The in-memory run the BigTIFF is compared with: 16-bit frames, 4 distinct
# ones cycled (the cache sees new data, as it does from a file).
DISTINCT_U16 = ("--type", "u16", "--distinct", "4")


def distinct_pass(a):
    """The whole pass over as many distinct 16-bit frames as the files hold:
    the same amount of new data as the run from the files reads (one frame
    passed 8 times is partly still in the caches)."""
    return ("--type", "u16", "--whole-pass", "--distinct", str(a.frames))


def rate_from(out):
    m = re.search(r"= ([0-9.]+) frames/s", out)
    if not m:
        sys.exit(f"no rate in: {out}")
    return float(m.group(1))


def in_memory(bench, a, S, *options):
    """frames/s of `iic_bench frontend` on a.frames frames at sub-image S."""
    return rate_from(run([bench, "frontend", "--frames", str(a.frames), "--subimage", str(S), *options])[0])


def autocorr(a, frames, S, out, iic=None):
    _, rss, _ = run([iic or a.iic, "autocorr", "--quiet", "--frames", frames, "--subimage", str(S), "--out", out])
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)["frames_per_second"], rss


def write_frames(a, path, frames, folder=False):
    if os.path.exists(path):
        return
    cmd = [a.bench, "write-frames", "--out", path, "--frames", str(frames)] + (["--folder"] if folder else [])
    print(run(cmd)[0].strip(), flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("workdir")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sizes", type=int, nargs="+", default=[448, 449])
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--large", type=int, default=200, help="frames of the BigTIFF for the memory row (0: skip)")
    p.add_argument("--large-repeats", type=int, default=3, help="passes over the BigTIFF per size (medians)")
    p.add_argument("--iic", default=os.path.join(ROOT, "build/bin/iic"))
    p.add_argument("--bench", default=os.path.join(ROOT, "build/bin/iic_bench"))
    p.add_argument("--baseline-bench", help="another build's iic_bench: its in-memory rate beside this build's")
    p.add_argument("--baseline-iic", help="another build's iic, with --baseline-bench: that build's whole pass in memory and its run from the TIFF stack, paired, beside this build's")
    a = p.parse_args()
    os.makedirs(a.workdir, exist_ok=True)
    w = lambda *n: os.path.join(a.workdir, *n)
    write_frames(a, w("stack.tif"), a.frames)
    write_frames(a, w("folder"), a.frames, folder=True)
    if a.large:
        write_frames(a, w("large.tif"), a.large)

    rows = []
    for S in a.sizes:
        autocorr(a, w("stack.tif"), S, w("out"))  # the first run measures the FFTW plan (wisdom)
        r = {k: [] for k in ("mem64", "mem16", "mem16x4", "mem16pass", "mem16passx", "stack", "folder", "numpy")}
        if a.baseline_bench:
            r["baseline64"] = []
        if a.baseline_bench and a.baseline_iic:
            r["baseline_passx"], r["baseline_stack"] = [], []
        rss = []
        for _ in range(a.repeats):
            if a.baseline_bench:
                r["baseline64"].append(in_memory(a.baseline_bench, a, S))
            r["mem64"].append(in_memory(a.bench, a, S))
            r["mem16"].append(in_memory(a.bench, a, S, "--type", "u16"))
            r["mem16x4"].append(in_memory(a.bench, a, S, *DISTINCT_U16))
            r["mem16pass"].append(in_memory(a.bench, a, S, "--type", "u16", "--whole-pass"))
            # Each run from the stack right after the whole pass over the same
            # frames in memory: their ratio is taken round by round (paired),
            # which the machine's wandering speed disturbs less than a ratio of
            # medians.
            if a.baseline_bench and a.baseline_iic:
                r["baseline_passx"].append(in_memory(a.baseline_bench, a, S, *distinct_pass(a)))
                r["baseline_stack"].append(autocorr(a, w("stack.tif"), S, w("out"), a.baseline_iic)[0])
            r["mem16passx"].append(in_memory(a.bench, a, S, *distinct_pass(a)))
            fps, m = autocorr(a, w("stack.tif"), S, w("out"))
            r["stack"].append(fps)
            rss.append(m)
            r["folder"].append(autocorr(a, w("folder"), S, w("out"))[0])
            r["numpy"].append(rate_from(run(["/usr/bin/python3", os.path.join(HERE, "frontend_numpy.py"), "--from", w("folder"), "--subimage", str(S)])[0]))
        med = {k: statistics.median(v) for k, v in r.items()}
        med["paired"] = statistics.median(x / y for x, y in zip(r["stack"], r["mem16passx"]))
        if r.get("baseline_stack") and r.get("baseline_passx"):
            med["baseline_paired"] = statistics.median(x / y for x, y in zip(r["baseline_stack"], r["baseline_passx"]))
        rows.append((S, med, statistics.median(rss)))
        print(f"S={S}: " + ", ".join(f"{k} {v:.2f}" for k, v in med.items()) + " frames/s", flush=True)
        print(f"S={S} ranges: " + ", ".join(f"{k} {min(v):.2f}-{max(v):.2f}" for k, v in r.items()), flush=True)

    large = {}
    if a.large:
        # Read it all once first: the runs above may have pushed part of the
        # 4.8 GB out of the page cache, and every column is timed warm.
        run([a.bench, "read-frames", w("large.tif")])
        decode = rate_from(run([a.bench, "read-frames", w("large.tif")])[0])
        for S in a.sizes:
            # Each pass beside an in-memory run of the same build, interleaved:
            # the machine's speed wanders between runs.
            beside, passes, big_rss = [], [], []
            for _ in range(a.large_repeats):
                beside.append(in_memory(a.bench, a, S, *DISTINCT_U16))
                fps, m = autocorr(a, w("large.tif"), S, w("out"))
                passes.append(fps)
                big_rss.append(m)
            large[S] = (statistics.median(passes), max(big_rss), statistics.median(beside))
    print("\n| S | in memory, double frames | in memory, 16-bit frames | in memory, 4 distinct 16-bit frames |"
          f" in memory, whole pass, one 16-bit frame {a.frames} times | in memory, whole pass, {a.frames} distinct 16-bit frames |"
          " from a TIFF stack | from a folder of TIFFs |"
          + (f" from a {a.large}-frame BigTIFF |" if a.large else "")
          + f" numpy rfft2 from the folder | stack / in memory (whole pass, {a.frames} distinct; median of the rounds' ratios) | stack / in memory (whole pass, one frame) |"
          + (" BigTIFF / in memory beside it (16-bit, 4 distinct) |" if a.large else "") + " stack / numpy |")
    print("|---" * (12 + 2 * bool(a.large)) + "|")
    for S, m, _ in rows:
        big = f" {large[S][0]:.2f} |" if a.large else ""
        big_ratio = f" {large[S][0] / large[S][2]:.2f} |" if a.large else ""
        print(f"| {S} | {m['mem64']:.2f} | {m['mem16']:.2f} | {m['mem16x4']:.2f} | {m['mem16pass']:.2f} | {m['mem16passx']:.2f} | {m['stack']:.2f} | {m['folder']:.2f} |{big} {m['numpy']:.2f} | "
              f"{m['paired']:.2f} | {m['stack'] / m['mem16pass']:.2f} |{big_ratio} {m['stack'] / m['numpy']:.1f}x |")
    print(f"\nframes/s: medians of {a.repeats} runs of {a.frames} frames (3000 x 4000, 16-bit) for the in-memory, stack, "
          f"folder and numpy columns; the BigTIFF column: medians of {a.large_repeats} passes over the whole stack, "
          "each after an in-memory run (4 distinct 16-bit frames) for its ratio")
    if a.baseline_bench:
        print("in memory, double frames, baseline build: " + ", ".join(f"S={S} {m['baseline64']:.2f}" for S, m, _ in rows))

    if a.baseline_bench and a.baseline_iic:
        print(f"baseline build, whole pass over {a.frames} distinct 16-bit frames in memory / from the TIFF stack / "
              "their ratio (median of the rounds'): "
              + ", ".join(f"S={S} {m['baseline_passx']:.2f} / {m['baseline_stack']:.2f} / {m['baseline_paired']:.2f}" for S, m, _ in rows))
    if a.large:
        size_gb = os.path.getsize(w("large.tif")) / 1e9
        print(f"decoding alone (iic_bench read-frames, the BigTIFF): {decode:.1f} frames/s")
        for S, m, rss8 in rows:
            print(f"peak RSS of iic autocorr, S={S}: {a.frames} frames {rss8:.0f} MB; "
                  f"{a.large} frames (BigTIFF, {size_gb:.1f} GB) {large[S][1]:.0f} MB (the largest of its passes)")


if __name__ == "__main__":
    main()
