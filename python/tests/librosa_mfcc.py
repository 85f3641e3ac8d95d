"""Reference MFCCs: for each signal listed in the manifest (raw float64
little-endian files), writes librosa.feature.mfcc(y=y, sr=sr) with default
parameters as raw float64, row-major (n_mfcc, frames)."""
import json
import sys

import librosa
import numpy as np

manifest = json.load(open(sys.argv[1]))
for case in manifest:
    y = np.fromfile(case["signal"], dtype="<f8")
    m = librosa.feature.mfcc(y=y, sr=case["sr"])
    assert m.dtype == np.float64, m.dtype
    np.ascontiguousarray(m).astype("<f8").tofile(case["out"])
    case["shape"] = list(m.shape)
print(json.dumps(manifest))
