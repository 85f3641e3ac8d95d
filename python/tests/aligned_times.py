"""Prints each sample's capture time of one topic, as stamped and moved
onto the recorder's clock by pwf's Python reader: `aligned_times.py
RECORDING TOPIC` → JSON [[stamped, aligned], …]."""
import json
import sys

import pwf

recording = pwf.Recording(sys.argv[1])
stamped = recording.samples(sys.argv[2])
aligned = recording.samples(sys.argv[2], aligned=True)
print(json.dumps([[s.t_ns, a.t_ns] for s, a in zip(stamped, aligned, strict=True)]))
