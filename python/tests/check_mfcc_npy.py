"""Compares `pwf mfcc` output with librosa on the same WAV: prints the max
absolute difference. argv: WAV NPY CHANNEL|mix"""
import sys

import librosa
import numpy as np
import soundfile

wav, npy, which = sys.argv[1], sys.argv[2], sys.argv[3]
data, sr = soundfile.read(wav, dtype="float64", always_2d=True)
y = data.mean(axis=1) if which == "mix" else data[:, int(which)]
reference = librosa.feature.mfcc(y=y, sr=sr)
ours = np.load(npy)
assert ours.dtype == np.float32, ours.dtype
assert ours.shape == reference.shape, (ours.shape, reference.shape)
print(float(np.max(np.abs(ours.astype(np.float64) - reference))))
