"""Markdown table, summary and montage from bench/real_data_table.sh's output.

usage: python3 real_data_report.py OUT_DIR [--montage docs/real_data_montage.png]
Prints the README's table (consistency / data error per file, method and
conditioning) and how often conditioning lowered each figure, including the
consistency with the same method's own (same conditioning) reconstruction of
the cleanest estimate when the table has it. Bench-only:
needs Debian's python3-pil.
"""
import argparse
import csv
import os
import statistics

from PIL import Image

p = argparse.ArgumentParser()
p.add_argument("out")
p.add_argument("--montage")
a = p.parse_args()

rows = {}
order = []
with open(os.path.join(a.out, "table.tsv")) as f:
    for r in csv.DictReader(f, delimiter="\t"):
        key = r["file"]
        if key not in rows:
            rows[key] = {}
            order.append(key)
        own = r.get("consistency_with_own_cleanest")
        rows[key][(r["method"], r["conditioning"])] = (float(r["consistency_with_cleanest"]), float(r["data_error"]),
                                                       float(own) if own else None)


def label(name):
    if name.startswith("Sim_"):
        exposure = name.split("_with_2_distinct_")[1].split("_sec")[0]
        return f"sim {name[-1]}, {exposure} s"
    obj = name[0]
    if "_n50_" in name:
        return f"real {obj}, n50"
    return f"real {obj}, n2, {name.split('_')[-1]}"


def sort_key(name):
    # Real: by object, then n2 by number of patches, then n50; simulated: by
    # object, then exposure.
    if name.startswith("Sim_"):
        return (1, name[-1], float(name.split("_with_2_distinct_")[1].split("_sec")[0]))
    n = 1000 if "_n50_" in name else int(name.split("npatch")[1])
    return (0, name[0], n)


order.sort(key=sort_key)
refs = {"5_n50_corr_x100_nzero1", "7_n50_corr_x100_nzero1", "F_n50_corr_x100_nzero1", "t_n50_corr_x100_nzero1",
        "Sim_corr_est_with_2_distinct_1_sec_images_letterL", "Sim_corr_est_with_2_distinct_1_sec_images_letterN"}
print("| estimate | HIO raw | HIO conditioned | DIP raw | DIP conditioned |")
print("|---|---|---|---|---|")
better = {}  # (method, figure, group) -> raw - conditioned, per file
for name in order:
    cells = []
    group = "simulated" if name.startswith("Sim_") else "real"
    for m in ("hio", "dip"):
        for tag in ("raw", "cond"):
            v = rows[name].get((m, tag))
            if v is None:
                cells.append("")
            elif m == "dip" and tag == "cond" and name in refs:
                cells.append(f"(reference) / {v[1]:.2f}")
            else:
                cells.append(f"{v[0]:.2f} / {v[1]:.2f}")
        raw, cond = rows[name].get((m, "raw")), rows[name].get((m, "cond"))
        if raw and cond:
            if not (m == "dip" and name in refs):
                better.setdefault((m, "consistency", group), []).append(raw[0] - cond[0])
            better.setdefault((m, "data error", group), []).append(raw[1] - cond[1])
            if name not in refs and raw[2] is not None and cond[2] is not None:
                better.setdefault((m, "consistency with its own reference", group), []).append(raw[2] - cond[2])
    print(f"| {label(name)} | " + " | ".join(cells) + " |")
print()
for (m, what, group), d in sorted(better.items()):
    print(f"- {m.upper()} {what}, {group} estimates: lower with conditioning on {sum(x > 0 for x in d)} of {len(d)}, "
          f"median change {-statistics.median(d):+.3f}")

if a.montage:
    from PIL import ImageDraw

    # Rows: the cleanest estimate of each object and one noisier one, each
    # named on the left; columns, titled: the measured autocorrelation
    # (sqrt), DIP conditioned, HIO conditioned, DIP raw, HIO raw; under each
    # reconstruction its consistency (registered error against the
    # reference: DIP conditioned on the cleanest estimate).
    pick = ["5_n50_corr_x100_nzero1", "7_n50_corr_x100_nzero1", "F_n50_corr_x100_nzero1", "t_n50_corr_x100_nzero1",
            "t_n2_corr_x100_nzero1_npatch25", "F_n2_corr_x100_nzero1_npatch25",
            "Sim_corr_est_with_2_distinct_1_sec_images_letterL", "Sim_corr_est_with_2_distinct_1_sec_images_letterN",
            "Sim_corr_est_with_2_distinct_0.0625_sec_images_letterL",
            "Sim_corr_est_with_2_distinct_0.0625_sec_images_letterN"]
    columns = [("measured", None, None), ("DIP conditioned", "dip", "cond"), ("HIO conditioned", "hio", "cond"),
               ("DIP raw", "dip", "raw"), ("HIO raw", "hio", "raw")]
    tile, gap, head, side, foot = 96, 6, 18, 128, 14
    names = [n for n in pick if os.path.isdir(os.path.join(a.out, "cond", "items", n))]
    legend = "under each reconstruction: its consistency (registered error against the reference)"
    sheet = Image.new("L", (side + len(columns) * (tile + gap), head + len(names) * (tile + foot + gap) + foot), 255)
    draw = ImageDraw.Draw(sheet)
    for c, (title, _, _) in enumerate(columns):
        draw.text((side + c * (tile + gap) + 2, 3), title, fill=0)
    for r, name in enumerate(names):
        y = head + r * (tile + foot + gap)
        draw.text((2, y + tile // 2 - 5), label(name), fill=0)
        for c, (_, m, tag) in enumerate(columns):
            x = side + c * (tile + gap)
            d = os.path.join(a.out, tag or "cond", "items", name)
            if m is None:
                # condition_preview.png: three titled cells side by side, each
                # its image (square) at the bottom with 3 px either side; the
                # first is the measured autocorrelation.
                prev = Image.open(os.path.join(d, "condition_preview.png")).convert("L")
                t = prev.width // 3 - 6
                im = prev.crop((3, prev.height - t, 3 + t, prev.height))
            else:
                im = Image.open(os.path.join(d, f"recon_{m}.png")).convert("L")
                v = rows[name].get((m, tag))
                if v is not None:
                    text = "reference" if (m, tag) == ("dip", "cond") and name in refs else f"{v[0]:.2f}"
                    draw.text((x + 2, y + tile + 2), text, fill=0)
            sheet.paste(im.resize((tile, tile), Image.NEAREST), (x, y))
    draw.text((2, sheet.height - foot + 1), legend, fill=0)
    sheet.save(a.montage)
