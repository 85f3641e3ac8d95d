"""Taps a live pwf rig from Python: subscribes through the router, decodes
each sample with cbor2, and prints per-stream counts as JSON once it has
seen enough arm state and audio (or times out)."""
import json
import sys
import threading
import time

import cbor2
import zenoh

endpoint, want_arm, want_audio = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
config = zenoh.Config()
config.insert_json5("mode", '"client"')
config.insert_json5("connect/endpoints", json.dumps([endpoint]))
config.insert_json5("scouting/multicast/enabled", "false")

counts = {}
problems = []
lock = threading.Lock()
enough = threading.Event()


def on_sample(sample):
    key = str(sample.key_expr)
    encoding = str(sample.encoding)
    try:
        decoded = cbor2.loads(sample.payload.to_bytes())
        assert encoding.startswith("application/cbor;pwf."), encoding
        assert isinstance(decoded["seq"], int) and isinstance(decoded["t_ns"], int)
        body = decoded["body"]
        if key.endswith("/arm/state"):
            assert len(body["joint_position_rad"]) == 7
        if key.endswith("/audio"):
            assert isinstance(body["data"], bytes) and body["sample_rate_hz"] == 48000
    except Exception as e:  # reported, and fails the test
        problems.append(f"{key}: {e!r}")
        return
    with lock:
        counts[key] = counts.get(key, 0) + 1
        arm = sum(n for k, n in counts.items() if k.endswith("/arm/state"))
        audio = sum(n for k, n in counts.items() if k.endswith("/audio"))
        if arm >= want_arm and audio >= want_audio:
            enough.set()


with zenoh.open(config) as session:
    subscriber = session.declare_subscriber("pwf/lab1/**", on_sample)
    print("subscribed", flush=True)
    enough.wait(timeout=120)
    time.sleep(0.2)
    with lock:
        print(json.dumps({"counts": counts, "problems": problems[:5]}, sort_keys=True), flush=True)
