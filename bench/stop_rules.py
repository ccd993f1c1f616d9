"""Stopping rules for the DIP ensemble, replayed on the traces of runs with a truth.

usage: /usr/bin/python3 bench/stop_rules.py RUNS_DIR [RUNS_DIR ...]
RUNS_DIR: a folder of run folders with trace_dip.csv (bench/quality.sh's OUT/runs),
run with `dip.ensemble: 2`. A member's trajectory does not depend on when it
stops, so a shorter run is a prefix of its trace: each rule below is replayed
on the traces and scored by the registered error against the truth (the
trace's image_error) of the iterate each member keeps, averaged over the two
members (the ensemble's own average is not in the trace), against what the
run's own rule kept. "time": the longer member's iterations (the ensemble's
wall time side by side) against the run's. Rules: each member's patience P
(no relative improvement of the held-out error by 1e-4 in P iterations), and
both members ending at the first one's own stop plus M iterations, and from
the first one's stop each other member ending once it has gone S iterations
without improving (a member still improving goes on; the current
build's rule, with S = 50). Run on traces made with the rule "each member
to its own stop" (patience 200; a build before the shared stop): the
current build's traces end at each member's end, so a rule that would run
a member longer cannot be replayed on them.
Bench-only: needs python3-numpy.
"""
import csv
import glob
import sys

import numpy as np

TOLERANCE = 1e-4
ITERATIONS = 1500  # dip.iterations' default: a member that ran them all ended by itself
PATIENCES = (200, 150, 100, 50)
MARGINS = (0, 50, 100)
STALLS = (50, 100)


def members(path):
    rows = list(csv.DictReader(open(path)))
    if not rows or "image_error" not in rows[0] or "holdout_error" not in rows[0]:
        return []
    return [(np.array([float(x["holdout_error"]) for x in rows if x["run"] == run]),
             np.array([float(x["image_error"]) for x in rows if x["run"] == run]))
            for run in sorted({r["run"] for r in rows})]


def own_stop(held, patience):
    """The iteration after which the rule stops the member (its last if never)."""
    return stalled_after(held, len(held), patience, patience)


def kept(held, image, stop):
    return image[int(np.argmin(held[:stop + 1]))]


def replay(runs, stops_of):
    """Mean member error and the longer member's iterations under a rule."""
    errors, iterations = [], 0
    for m in runs:
        stops = stops_of(m)
        errors.append(np.mean([kept(h, im, s) for (h, im), s in zip(m, stops)]))
        iterations += max(stops) + 1
    return np.array(errors), iterations


def each_alone(patience):
    return lambda m: [own_stop(h, patience) for h, _ in m]


def stalled_after(held, first, patience, stall):
    """Its own stop, or the first iteration from `first` on that has gone
    `stall` iterations without an improvement, whichever comes first."""
    best, last = np.inf, 0
    for t, v in enumerate(held):
        if v < best * (1 - TOLERANCE):
            best, last = v, t
        if t - last >= patience or (t >= first and t - last >= stall):
            return t
    return len(held) - 1


def together_unless_improving(patience, stall):
    def stops(m):
        first = min(own_stop(h, patience) for h, _ in m)
        return [stalled_after(h, first, patience, stall) for h, _ in m]
    return stops


def together(patience, margin):
    def stops(m):
        first = min(own_stop(h, patience) for h, _ in m) + margin
        return [min(first, own_stop(h, patience)) for h, _ in m]
    return stops


def to_own_stop(m, patience=200):
    """Each member's trace runs to its own stop or the iteration budget
    (else a shared stop cut it short, and no rule can be replayed on it)."""
    def ended_itself(held):
        best, last = np.inf, 0
        for t, v in enumerate(held):
            if v < best * (1 - TOLERANCE):
                best, last = v, t
        return len(held) - 1 - last >= patience or len(held) >= ITERATIONS
    return all(ended_itself(h) for h, _ in m)


for folder in sys.argv[1:]:
    runs = [m for f in sorted(glob.glob(folder + "/*/trace_dip.csv")) for m in [members(f)] if len(m) == 2]
    cut = [m for m in runs if not to_own_stop(m)]
    runs = [m for m in runs if to_own_stop(m)]
    if cut:
        print(f"{folder}: {len(cut)} runs left out: a member's trace ends before its own stop (a shared stop's run)")
    if not runs:
        print(f"{folder}: no two-member DIP traces with a truth that run to each member's own stop")
        continue
    base, base_its = replay(runs, each_alone(200))
    print(f"{folder}: {len(runs)} runs; each member to its own stop (patience 200): {np.median(base):.3f}")
    rules = [(f"each alone, patience {p}", each_alone(p)) for p in PATIENCES[1:]]
    rules += [(f"together at the first stop + {mg} (patience {p})", together(p, mg)) for p in PATIENCES[:2] for mg in MARGINS]
    rules += [(f"from the first stop, each once {st} iterations without improving (patience 200)",
               together_unless_improving(200, st)) for st in STALLS]
    for label, rule in rules:
        e, its = replay(runs, rule)
        d = e - base
        print(f"  {label}: {np.median(e):.3f} (better {(d < -0.01).sum()}, worse {(d > 0.01).sum()}, "
              f"mean change {d.mean():+.4f}); time {its / base_its:.2f}")
