"""Reads `pwf features` output the way a researcher would: pandas for the
per-trial table, numpy for the matrices. Prints what it found as JSON."""
import json
import sys

import numpy as np
import pandas as pd

out = sys.argv[1]
trials = pd.read_csv(f"{out}/trials.csv")
a_play = np.load(f"{out}/a_play.npy")
pca = np.load(f"{out}/a_play_pca.npy")
columns = open(f"{out}/a_play_columns.txt").read().split()
print(json.dumps({
    "rows": len(trials),
    "foods": sorted(trials["food"].unique().tolist()),
    "hardness": trials["hardness"].tolist(),
    "delta_z_mm_by_food": (trials.groupby("food")["delta_z_m"].mean() * 1e3).to_dict(),
    "p_dtypes": [str(trials[c].dtype) for c in ("z_f_m", "delta_z_m", "w_g_m")],
    "a_play_shape": list(a_play.shape),
    "a_play_dtype": str(a_play.dtype),
    "columns": len(columns),
    "pca_shape": list(pca.shape),
    "nan_rows": int(np.isnan(a_play).any(axis=1).sum()),
}))
