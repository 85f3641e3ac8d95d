"""Taps a live pwf rig from Python with pwf's package: subscribes through
the router and prints per-stream counts as JSON once it has seen enough
arm state and of every microphone's audio (or times out)."""
import json
import sys
import time

import pwf

endpoint, want_arm, want_audio = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
counts = {}
problems = []
deadline = time.monotonic() + 120
with pwf.Rig(pwf.Connection.client_of(endpoint, rig="lab1")) as rig, rig.tap(timeout_s=30) as tap:
    print("subscribed", flush=True)
    try:
        for live in tap:
            body = live.sample.body
            if live.key.endswith("/arm/state") and len(body["joint_position_rad"]) != 7:
                problems.append(f"{live.key}: {len(body['joint_position_rad'])} joints")
            if live.key.endswith("/audio") and not (isinstance(body["data"], bytes) and body["sample_rate_hz"] == 48000):
                problems.append(f"{live.key}: not 48 kHz audio bytes")
            counts[live.key] = counts.get(live.key, 0) + 1
            arm = sum(n for k, n in counts.items() if k.endswith("/arm/state"))
            # Enough of every microphone, not of them all together.
            audio = min((n for k, n in counts.items() if k.endswith("/audio")), default=0)
            if (arm >= want_arm and audio >= want_audio) or time.monotonic() > deadline:
                break
    except pwf.PwfError as e:  # a sample that is not pwf's envelope
        problems.append(str(e))
print(json.dumps({"counts": counts, "problems": problems[:5]}, sort_keys=True), flush=True)
