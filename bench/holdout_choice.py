"""How well the held-out lags choose the DIP's result, from the traces of runs with a truth.

usage: /usr/bin/python3 bench/holdout_choice.py RUNS_DIR [RUNS_DIR ...]
RUNS_DIR: a folder of run folders with trace_dip.csv (bench/quality.sh's OUT/runs,
bench/exposure_series.sh's OUT/items). For every ensemble member of every run,
the registered error against the truth (the trace's image_error) of the iterate
the held-out error chooses (the default), of the trajectory's best iterate (an
oracle that needs the truth), of the lowest-loss iterate and of the iterate a
centred moving average of the held-out error over W iterations would choose, and
of the first iterate whose data error reaches TAU times the data's own noise error
(the discrepancy principle; summary.json's noise_fourier_error), and of the earliest
iterate whose held-out error is within EPS (relative) of its minimum (the
one-standard-error rule of cross-validation: of the iterates the held-out lags
cannot tell apart, the earliest, the smoothest).
Medians per folder; "better" / "worse": members whose error changes by more
than 0.01 against the default's choice. Bench-only: needs python3-numpy.
"""
import csv
import glob
import json
import os
import sys

import numpy as np

WINDOWS = (11, 31, 61)
TAUS = (0.3, 0.5)
EPSILONS = (0.02, 0.05)


def members(path):
    rows = list(csv.DictReader(open(path)))
    if not rows or "image_error" not in rows[0] or "holdout_error" not in rows[0]:
        return
    for run in sorted({r["run"] for r in rows}):
        r = [x for x in rows if x["run"] == run]
        if len(r) >= 30:
            yield (np.array([float(x[k]) for x in r]) for k in ("holdout_error", "image_error", "loss", "data_error"))


def smoothed_argmin(h, w):
    k = np.ones(w) / w
    return np.argmin(np.convolve(h, k, "same") / np.convolve(np.ones_like(h), k, "same"))


def discrepancy_stop(data, level):
    """The first iterate whose data error is at most `level` (else the last)."""
    reached = np.nonzero(data <= level)[0]
    return reached[0] if len(reached) else len(data) - 1


def alternatives(held, data, noise):
    """(label, chosen iterate) for each rule set against the held-out choice."""
    return ([(f"smoothed over {w}", smoothed_argmin(held, w)) for w in WINDOWS] +
            [(f"data error at {tau} x the noise's", discrepancy_stop(data, tau * noise)) for tau in TAUS] +
            [(f"earliest within {eps} of the minimum", np.nonzero(held <= held.min() * (1 + eps))[0][0])
             for eps in EPSILONS])


for folder in sys.argv[1:]:
    chosen, labels = [], []
    for f in sorted(glob.glob(folder + "/*/trace_dip.csv")):
        summary = json.load(open(os.path.join(os.path.dirname(f), "summary.json")))
        noise = summary["methods"]["dip"].get("total_variation", {}).get("noise_fourier_error", 0)
        for held, image, loss, data in members(f):
            rules = alternatives(held, data, noise)
            labels = [label for label, _ in rules]
            chosen.append([image[np.argmin(held)], image.min(), image[np.argmin(loss)]] + [image[i] for _, i in rules])
    if not chosen:
        print(f"{folder}: no DIP traces with a truth")
        continue
    c = np.array(chosen)
    line = (f"{folder}: {len(c)} members; held-out choice {np.median(c[:, 0]):.3f}, "
            f"best on the trajectory {np.median(c[:, 1]):.3f}, lowest loss {np.median(c[:, 2]):.3f}")
    for k, label in enumerate(labels, start=3):
        d = c[:, k] - c[:, 0]
        line += f"; {label}: {np.median(c[:, k]):.3f} (better {(d < -0.01).sum()}, worse {(d > 0.01).sum()})"
    print(line)
