"""Times librosa.feature.mfcc(y=y, sr=sr) with default parameters on a raw
little-endian float64 signal, as float64 and as float32 (librosa.load's
dtype). One untimed call per dtype first, so numba's compilation and
librosa's caches are left out; then REPEATS timed calls each. Prints the
per-call times in seconds as JSON: {"float64": [...], "float32": [...]}."""
import json
import sys
import time

import librosa
import numpy as np

signal, sr, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
y64 = np.fromfile(signal, dtype="<f8")
times = {}
for name, y in (("float64", y64), ("float32", y64.astype(np.float32))):
    librosa.feature.mfcc(y=y, sr=sr)
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        librosa.feature.mfcc(y=y, sr=sr)
        runs.append(time.perf_counter() - start)
    times[name] = runs
print(json.dumps(times))
