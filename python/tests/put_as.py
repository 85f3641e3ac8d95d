"""Puts samples with a given Zenoh config (an identity of a secured rig):
`put_as.py CONFIG KEY COUNT FIRST_SEQ`. Each is a valid pwf.ClockOffset/1
sample, so a recorder that received one would record it. Prints `put N`;
a put the router's access control denies is dropped silently, which is
what the caller checks for."""
import sys
import time

import zenoh

import pwf

config_path, key, count, first_seq = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
config = zenoh.Config.from_file(config_path)
with zenoh.open(config) as session:
    publisher = session.declare_publisher(
        key,
        encoding=zenoh.Encoding("application/cbor;pwf.ClockOffset/1"),
        congestion_control=zenoh.CongestionControl.BLOCK,
    )
    # The router's subscriptions reach a new session a moment after it
    # opens (over QUIC, a handshake later): a put before that goes nowhere.
    # Behind the rig's access control the match is never reported, even for
    # puts that arrive, so this waits its full 5 s there: the test starts
    # its puts side by side for that reason.
    deadline = time.monotonic() + 5.0
    while not publisher.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.02)
    for i in range(count):
        body = {"agent": "intruder", "offset_ns": 0, "rtt_ns": 0, "exchanges": 1}
        publisher.put(pwf.encode_sample(first_seq + i, time.time_ns(), body))
        time.sleep(0.01)
    time.sleep(0.5)  # let the last puts leave before the session closes
print(f"put {count}", flush=True)
