#!/usr/bin/env python3
"""Writes the knife's slicing demonstrations: stroke_1.csv ... stroke_4.csv.

These stand in for kinesthetic demonstrations, where a person guides the
knife arm through one slicing stroke and the arm records its end effector at
200 Hz. Each stroke, in the knife's frame (x along the blade, forward; y
across it; z up; metres, from the stroke's start):

- the hand accelerates the blade forward and brings it back (a sawing
  draw), with a peak reach of 55-70 mm;
- it sinks 6-10 mm while doing so, most of it in the forward draw, where
  the blade bites;
- it wavers across the blade by a millimetre or two;
- the stroke lasts 1.2-1.6 s, starts and ends at rest, and is not quite
  symmetric: people push faster than they pull back.

On top, the arm's position sensing adds white noise of 0.15 mm, and the
hand adds a slow tremor (a few hertz, 0.3 mm). Everything comes from one
seeded generator (Python's `random`, whose Mersenne Twister and `gauss` are
stable across versions), so running this again rewrites the same files:

    python3 agents/data/demonstrations/make_demonstrations.py [OUT_DIR]

The pwf tests check that the shipped files are exactly what this writes.
Only the standard library is needed.
"""

import math
import os
import random
import sys

RATE_HZ = 200
SEED = 20210727  # the paper's arXiv date
SENSOR_NOISE_M = 0.00015
TREMOR_M = 0.0003


def min_jerk(s):
    """Minimum-jerk progress 0 -> 1 for s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def stroke(rng):
    """One stroke's samples: a list of (t, x, y, z)."""
    duration = rng.uniform(1.2, 1.6)
    reach = rng.uniform(0.055, 0.070)
    depth = rng.uniform(0.006, 0.010)
    forward_share = rng.uniform(0.42, 0.5)  # pushing is the faster half
    waver = rng.uniform(0.001, 0.002)
    tremor_hz = rng.uniform(3.0, 6.0)
    tremor_phase = rng.uniform(0.0, 2.0 * math.pi)
    samples = int(round(duration * RATE_HZ)) + 1
    rows = []
    for k in range(samples):
        t = k / RATE_HZ
        s = t / duration
        if s < forward_share:
            x = reach * min_jerk(s / forward_share)
        else:
            x = reach * (1.0 - min_jerk((s - forward_share) / (1.0 - forward_share)))
        bite = min_jerk(s / forward_share)
        z = -depth * (0.8 * bite + 0.2 * min_jerk(s))
        y = waver * math.sin(math.pi * s) * math.sin(2.0 * math.pi * s)
        # The tremor fades in and out with the hand's motion, so the stroke
        # still starts and ends at rest.
        envelope = math.sin(math.pi * s) ** 2
        tremor = TREMOR_M * envelope * math.sin(2.0 * math.pi * tremor_hz * t + tremor_phase)
        rows.append(
            (
                t,
                x + tremor + rng.gauss(0.0, SENSOR_NOISE_M),
                y + rng.gauss(0.0, SENSOR_NOISE_M),
                z + 0.5 * tremor + rng.gauss(0.0, SENSOR_NOISE_M),
            )
        )
    return rows


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
    os.makedirs(out, exist_ok=True)
    rng = random.Random(SEED)
    for n in range(1, 5):
        path = os.path.join(out, f"stroke_{n}.csv")
        with open(path, "w", newline="\n") as f:
            f.write("t_s,x_m,y_m,z_m\n")
            for t, x, y, z in stroke(rng):
                f.write(f"{t:.3f},{x:.6f},{y:.6f},{z:.6f}\n")


if __name__ == "__main__":
    main()
