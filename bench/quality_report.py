"""Table and montage of bench/quality.sh's runs (docs/quality.md).

usage: python3 bench/quality_report.py OUT_DIR [--montage PNG] [--seed S]

Per data level and method: the median and worst registered error over every
object and seed, the DIP / HIO ratio of the medians, the grey disc's
median, and the median wall time. The montage  shows, for
one seed, each object's truth, HIO and DIP registered to it, per level
(PIL: Debian's python3-pil).
"""
import argparse
import glob
import json
import os
import statistics

LEVELS = ["clean", "r256", "r32", "r8", "photon", "short"]
LEVEL_NAMES = {"clean": "clean", "r256": "256 realizations", "r32": "32 realizations",
               "r8": "8 realizations", "photon": "32, 2 photons/px", "short": "128, 125 ms of light"}
METHODS = ["hio", "dip", "auto"]

p = argparse.ArgumentParser()
p.add_argument("out")
p.add_argument("--montage")
p.add_argument("--seed", default="0")
a = p.parse_args()

rows = []  # (object, level, seed, method, error, seconds)
for s in sorted(glob.glob(os.path.join(a.out, "runs", "*", "summary.json"))):
    case = os.path.basename(os.path.dirname(s))
    obj, level, seed = case.rsplit(".", 2)
    methods = json.load(open(s)).get("methods", {})
    for m, v in methods.items():
        if "registered_error" in v:
            rows.append((obj, level, seed[1:], m, v["registered_error"], v.get("wall_seconds", 0.0)))

present = [m for m in METHODS if any(r[3] == m for r in rows)]


def errors(level, method, obj=None):
    return [r[4] for r in rows if r[1] == level and r[3] == method and (obj is None or r[0] == obj)]


def seconds(level, method):
    return [r[5] for r in rows if r[1] == level and r[3] == method]


head = "| level | runs |" + "".join(" %s median | %s worst |" % (m.upper(), m.upper()) for m in present)
head += " DIP / HIO | grey disc HIO / DIP | seconds HIO / DIP |"
print(head)
print("|" + "---|" * (head.count("|") - 1))
for lev in LEVELS:
    h, d = errors(lev, "hio"), errors(lev, "dip")
    if not h and not d:
        continue
    line = "| %s | %d |" % (LEVEL_NAMES[lev], max(len(h), len(d)))
    for m in present:
        e = errors(lev, m)
        line += " %.3f | %.3f |" % (statistics.median(e), max(e)) if e else " - | - |"
    ratio = statistics.median(d) / statistics.median(h) if h and d and statistics.median(h) > 0 else float("nan")
    gh, gd = errors(lev, "hio", "grey-disc"), errors(lev, "dip", "grey-disc")
    grey = "%.3f / %.3f" % (statistics.median(gh), statistics.median(gd)) if gh and gd else "-"
    sh, sd = seconds(lev, "hio"), seconds(lev, "dip")
    secs = "%.1f / %.1f" % (statistics.median(sh), statistics.median(sd)) if sh and sd else "-"
    line += " %.2f | %s | %s |" % (ratio, grey, secs)
    print(line)

objects = sorted({r[0] for r in rows})
print("\nMedian over seeds, per object (HIO / DIP):\n")
print("| object |" + "".join(" %s |" % LEVEL_NAMES[l] for l in LEVELS))
print("|---|" + "---|" * len(LEVELS))
for obj in objects:
    cells = []
    for lev in LEVELS:
        h, d = errors(lev, "hio", obj), errors(lev, "dip", obj)
        cells.append("%.2f / %.2f" % (statistics.median(h), statistics.median(d)) if h and d else "-")
    print("| %s | %s |" % (obj, " | ".join(cells)))

if a.montage:
    from PIL import Image, ImageDraw

    # Only the levels that ran; a column per level (its name above), a tile
    # per truth / method (titled), a row per object (named on the left).
    levels = [l for l in LEVELS if any(r[1] == l for r in rows)]
    tile, gap, head, label = 64, 6, 30, 118
    cell_w = 3 * tile + gap
    sheet = Image.new("L", (label + len(levels) * cell_w, head + len(objects) * (tile + gap)), 255)
    draw = ImageDraw.Draw(sheet)
    for k, lev in enumerate(levels):
        x0 = label + k * cell_w
        draw.text((x0 + 2, 2), LEVEL_NAMES[lev], fill=0)
        for j, title in enumerate(("truth", "HIO", "DIP")):
            draw.text((x0 + j * tile + 2, 16), title, fill=0)
    for i, obj in enumerate(objects):
        y0 = head + i * (tile + gap)
        draw.text((2, y0 + tile // 2 - 5), obj, fill=0)
        for k, lev in enumerate(levels):
            case = "%s.%s.s%s" % (obj, lev, a.seed)
            paths = [os.path.join(a.out, "data", case, "truth.png")] + [
                os.path.join(a.out, "runs", case, "aligned_%s.png" % m) for m in ("hio", "dip")]
            for j, path in enumerate(paths):
                x = label + k * cell_w + j * tile
                if os.path.exists(path):
                    im = Image.open(path).convert("L").resize((tile, tile), Image.NEAREST)
                    sheet.paste(im, (x, y0))
                else:
                    draw.rectangle([x, y0, x + tile - 1, y0 + tile - 1], fill=128)
    sheet.save(a.montage)
    print("\nmontage: %s (seed %s)" % (a.montage, a.seed))
