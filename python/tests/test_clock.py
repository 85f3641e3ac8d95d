from pwf.clock import ClockOffsets

MS = 1_000_000


def offsets(*measurements):
    clock = ClockOffsets()
    for measured_ns, agent, offset_ns in measurements:
        clock.add(measured_ns, {"agent": agent, "offset_ns": offset_ns, "rtt_ns": 100_000, "exchanges": 8})
    return clock


def test_a_drifting_clock_is_followed_between_measurements():
    # The numbers of the Rust test of the same rule (recorder/src/offsets.rs):
    # 250 ms ahead at t = 10 s, 252 ms at t = 12 s, added out of order.
    clock = offsets((12_000 * MS, "arm", 252 * MS), (10_000 * MS, "arm", 250 * MS))
    assert abs(clock.to_recorder_clock("arm", 11_251 * MS) - 11_000 * MS) <= 10_000
    # Before the first and after the last, the nearest offset holds.
    assert clock.to_recorder_clock("arm", 5_250 * MS) == 5_000 * MS
    assert clock.to_recorder_clock("arm", 20_252 * MS) == 20_000 * MS
    assert clock.to_recorder_clock("camera", 0) is None


def test_halfway_offsets_round_away_from_zero_as_in_rust():
    clock = offsets((0, "mic", 0), (2, "mic", -1))
    # Halfway between 0 and -1 is -0.5, which Rust's f64::round makes -1.
    assert clock.to_recorder_clock("mic", 1) == 2
