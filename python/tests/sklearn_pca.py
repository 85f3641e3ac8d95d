"""Reference PCA: for each dataset in the manifest (raw float64, row-major
n × d), fits sklearn.decomposition.PCA(n_components=k) and writes its
components, explained variance (and ratio), mean and transformed data."""
import json
import sys

import numpy as np
from sklearn.decomposition import PCA

manifest = json.load(open(sys.argv[1]))
for case in manifest:
    x = np.fromfile(case["data"], dtype="<f8").reshape(case["n"], case["d"])
    pca = PCA(n_components=case["k"]).fit(x)
    out = {
        "components": pca.components_.tolist(),
        "explained_variance": pca.explained_variance_.tolist(),
        "explained_variance_ratio": pca.explained_variance_ratio_.tolist(),
        "mean": pca.mean_.tolist(),
        "transformed": pca.transform(x).tolist(),
    }
    json.dump(out, open(case["out"], "w"))
print("ok")
