"""Reads a recording's trials with pwf's Python package, as a researcher
would: labels, the arm's states, the sound and the frames of each trial,
the streams of a type pwf does not know, and the trial dataset. Prints
what it found as JSON."""
import json
import sys

import pwf

recording = pwf.Recording(sys.argv[1])
wrench_key = sys.argv[2]
trials = []
for data in recording.iter_trials():
    arm = data.arm()
    trials.append({
        "id": data.trial.id,
        "food": data.trial.labels["food"],
        "hardness": data.trial.labels["hardness"],
        "actions": sorted(data.trial.actions),
        "arm": len(arm),
        "arm_z_min_m": float(arm["ee_position_m_2"].min()),
        "audio_frames": {t: int(data.audio(t).samples.shape[0]) for t in data.topics("pwf.AudioChunk/1")},
        "frames": {t: [list(f.shape) for _, f in data.images(t)] for t in data.topics("pwf.Image/1")},
    })
wrench = recording.table(wrench_key)
dataset = pwf.TrialDataset(sys.argv[1], topics=["pwf/lab1/arm/state"])
print(json.dumps({
    "trials": trials,
    "wrench_rows": len(wrench),
    "wrench_columns": [c for c in wrench.columns if c.startswith(("force", "torque"))],
    "wrench_seq_gaps": int((wrench["seq"].diff().dropna() != 1).sum()),
    "dataset": len(dataset),
    "dataset_arm_shape": list(dataset[0]["arm"]["pwf/lab1/arm/state"].shape),
    "manifest_kind": recording.manifests["ft-py"]["kind"],
}))
