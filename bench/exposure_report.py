"""Consistency table and labelled montage of bench/exposure_series.sh's output.

usage: IIC=build/bin/iic /usr/bin/python3 bench/exposure_report.py OUT_DIR [--montage PNG]
For each series (the real short-exposure character; each simulated glyph)
and each method (hio, dip, auto): the registered error of every exposure's
reconstruction against the same method's reconstruction of the longest
exposure ("consistency", lower is better), the median over the series, the
median over all pairs of exposures of at least 62.5 ms (no reference at
all), and for the simulations the registered error against the truth.
Then the checks of the real-data issue: at every exposure >= 62.5 ms DIP at
most HIO + 0.02; DIP's series median and pairs median at most 0.8 x HIO's.
Bench-only: needs Debian's python3-numpy and python3-pil.
"""
import argparse
import concurrent.futures
import itertools
import json
import os
import re
import statistics
import subprocess
import sys

from PIL import Image, ImageDraw

p = argparse.ArgumentParser()
p.add_argument("out")
p.add_argument("--montage", help="default: OUT/montage_series.png")
a = p.parse_args()
iic = os.environ.get("IIC", "build/bin/iic")
METHODS = ("hio", "dip", "auto")


def exposure_ms(name):
    m = re.match(r"lowExp_(\w)_\d+_(\d+)usec", name)
    if m:
        return m.group(1), "real " + m.group(1), int(m.group(2)) / 1000.0
    m = re.match(r"sim_(.+)_([\d.]+)ms$", name)
    if m:
        return m.group(1), "sim " + m.group(1), float(m.group(2))
    return None


def _metrics(pair):
    r = subprocess.run([iic, "metrics", "--recon", pair[0], "--truth", pair[1], "--json"], capture_output=True, text=True)
    return json.loads(r.stdout)["registered_error"] if r.returncode == 0 else float("nan")


_cache = {}


def ms_text(ms):
    """1500.02 -> 1500, 62.523 -> 62.5, 7.831 -> 7.8: as people say the exposures."""
    return f"{ms:.0f}" if ms >= 100 else f"{ms:.1f}"


def registered_error(rec, ref):
    if (rec, ref) not in _cache:
        _cache[(rec, ref)] = _metrics((rec, ref))
    return _cache[(rec, ref)]


def prefetch(pairs):
    """Scores many pairs at once (each `iic metrics` call is mostly start-up)."""
    todo = [p for p in dict.fromkeys(pairs) if p not in _cache]
    with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
        for p, e in zip(todo, pool.map(_metrics, todo)):
            _cache[p] = e


series = {}  # label -> [(ms, folder)]
items = os.path.join(a.out, "items")
for name in sorted(os.listdir(items)):
    e = exposure_ms(name)
    if e and os.path.exists(os.path.join(items, name, "summary.json")):
        series.setdefault(e[1], []).append((e[2], os.path.join(items, name)))
for s in series.values():
    s.sort(reverse=True)
if not series:
    sys.exit(f"exposure_report: no finished item in {items} (a failed item's reason is in its folder's failed.json and log.txt)")

wanted = []
for label, runs in series.items():
    long_runs = [d for ms, d in runs if ms >= 62.5]
    for m in METHODS:
        ref = os.path.join(runs[0][1], f"recon_{m}.tiff")
        for _, d in runs:
            wanted.append((os.path.join(d, f"recon_{m}.tiff"), ref))
            if label.startswith("sim"):
                wanted.append((os.path.join(d, f"recon_{m}.tiff"), os.path.join(d, "truth.tiff")))
        for x, y in itertools.combinations(long_runs, 2):
            wanted.append((os.path.join(x, f"recon_{m}.tiff"), os.path.join(y, f"recon_{m}.tiff")))
prefetch(wanted)

checks = []
lines = []
for label, runs in series.items():
    ref = {m: os.path.join(runs[0][1], f"recon_{m}.tiff") for m in METHODS}
    cons = {m: [registered_error(os.path.join(d, f"recon_{m}.tiff"), ref[m]) for _, d in runs] for m in METHODS}
    truth = {m: [registered_error(os.path.join(d, f"recon_{m}.tiff"), os.path.join(d, "truth.tiff"))
                 for _, d in runs] for m in METHODS} if label.startswith("sim") else None
    long_runs = [d for ms, d in runs if ms >= 62.5]
    pairs = {m: statistics.median(registered_error(os.path.join(x, f"recon_{m}.tiff"), os.path.join(y, f"recon_{m}.tiff"))
                                  for x, y in itertools.combinations(long_runs, 2)) for m in METHODS}
    lines.append(f"\n**{label}** (consistency against the same method's {ms_text(runs[0][0])} ms reconstruction"
                 + ("; in brackets the registered error against the truth" if truth else "") + ")\n")
    lines.append("| exposure (ms) | " + " | ".join(m.upper() for m in METHODS) + " |")
    lines.append("|---|" + "---|" * len(METHODS))
    for k, (ms, _) in enumerate(runs):
        cells = [f"{cons[m][k]:.2f}" + (f" [{truth[m][k]:.2f}]" if truth else "") for m in METHODS]
        lines.append(f"| {ms_text(ms)} | " + " | ".join(cells) + " |")
    med = {m: statistics.median(cons[m][1:]) for m in METHODS}
    lines.append("| median (all but the reference) | " + " | ".join(f"{med[m]:.3f}" for m in METHODS) + " |")
    lines.append("| median over pairs >= 62.5 ms | " + " | ".join(f"{pairs[m]:.3f}" for m in METHODS) + " |")
    if truth:
        lines.append("| median error against the truth | " + " | ".join(f"{statistics.median(truth[m]):.3f}" for m in METHODS) + " |")
    worst = max((cons["dip"][k] - cons["hio"][k], ms) for k, (ms, _) in enumerate(runs[1:], 1) if ms >= 62.5)
    checks.append((label, worst, med["dip"] / med["hio"], pairs["dip"] / pairs["hio"]))

print("\n".join(lines))
print("\nChecks (DIP against HIO):\n")
print("| series | worst DIP - HIO at >= 62.5 ms (aim <= 0.02) | series median DIP / HIO (aim <= 0.8) | pairs median DIP / HIO (aim <= 0.8) |")
print("|---|---|---|---|")
for label, worst, r1, r2 in checks:
    print(f"| {label} | {worst[0]:+.2f} (at {ms_text(worst[1])} ms) | {r1:.2f} | {r2:.2f} |")

# The montage: one block per series, a row per method, a column per exposure, every one labelled.
tile, pad, head, side = 96, 4, 28, 70
blocks = []
for label, runs in series.items():
    w = side + len(runs) * (tile + pad)
    h = head + len(METHODS) * (tile + pad) + 16
    img = Image.new("L", (w, h), 255)
    d = ImageDraw.Draw(img)
    d.text((4, 2), label, fill=0)
    for c, (ms, _) in enumerate(runs):
        d.text((side + c * (tile + pad) + 2, 14), f"{ms_text(ms)} ms", fill=0)
    for r, m in enumerate(METHODS):
        y = head + r * (tile + pad)
        d.text((4, y + tile // 2 - 5), m.upper(), fill=0)
        for c, (_, folder) in enumerate(runs):
            f = os.path.join(folder, f"recon_{m}.png")
            if os.path.exists(f):
                img.paste(Image.open(f).convert("L").resize((tile, tile), Image.NEAREST), (side + c * (tile + pad), y))
    blocks.append(img)
W = max(b.width for b in blocks)
out = Image.new("L", (W, sum(b.height for b in blocks)), 255)
y = 0
for b in blocks:
    out.paste(b, (0, y))
    y += b.height
path = a.montage or os.path.join(a.out, "montage_series.png")
out.save(path)
print(f"\nmontage: {path}")
