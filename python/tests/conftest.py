"""Fixtures of pwf's Python suite: recordings written in pwf's layout (the
recorder's own files are read by the interop tests the Rust suite runs)."""

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer

import pwf

RIG = "lab1"
SECOND = 1_000_000_000


class RecordingWriter:
    """Writes MCAP files as pwf's recorder lays them out: one CBOR channel
    per topic with its JSON Schema, the publisher in the channel's
    metadata, capture time as publish time, manifests as metadata."""

    def __init__(self, path: Path):
        self._file = open(path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile="pwf")
        self._channels = {}
        self._seqs = {}

    def put(self, topic: str, schema: str, t_ns: int, body, log_time: int | None = None) -> None:
        """Writes one sample captured at ``t_ns``, received at ``log_time``
        (by default, just after)."""
        if topic not in self._channels:
            schema_id = self._writer.register_schema(schema, "jsonschema", b"{}")
            self._channels[topic] = self._writer.register_channel(
                topic, "cbor", schema_id, {"pwf.publisher": "a1b2"}
            )
        seq = self._seqs.get(topic, 0)
        self._seqs[topic] = seq + 1
        data = pwf.encode_sample(seq, t_ns, body)
        received = t_ns + 1_000 if log_time is None else log_time
        self._writer.add_message(self._channels[topic], received, data, t_ns, seq)

    def manifest(self, agent: str, keys: list[str]) -> None:
        info = {"name": agent, "streams": [{"key": k} for k in keys]}
        self._writer.add_metadata(f"pwf.agent.{agent}", {"manifest": json.dumps(info)})

    def close(self) -> None:
        self._writer.finish()
        self._file.close()


def labels(trial_id: str, food: str) -> dict:
    return {
        "id": trial_id, "kind": "play", "food": food, "cooked": False, "slice_type": 1,
        "trial": 0, "hardness": "hard", "juiciness": "medium", "thickness_mm": 10.0,
        "angle_deg": 0.0, "in_hand": False,
    }


def arm_state(z: float) -> dict:
    return {
        "joint_position_rad": [0.1] * 7, "joint_velocity_rad_s": [0.0] * 7,
        "joint_torque_nm": [0.0] * 7, "ee_position_m": [0.4, 0.0, z],
        "ee_orientation_xyzw": [0.0, 0.0, 0.0, 1.0], "wrench": [0.0, 0.0, 5.0, 0.0, 0.0, 0.0],
        "gripper_width_m": 0.08, "gripper_force_n": 0.0,
    }


def chunk(first_frame: int, values) -> dict:
    data = np.asarray(values, "<f4").tobytes()
    return {"sample_rate_hz": 1000, "channels": 1, "format": "f32le", "first_frame": first_frame, "data": data}


def play_trial(writer: RecordingWriter, trial_id: str, food: str, start_ns: int) -> None:
    """One trial: its events, 10 arm states, and 4 audio chunks of 10 frames."""
    events = f"pwf/{RIG}/events"
    trial = labels(trial_id, food)

    def event(kind, t, action=None):
        writer.put(events, "pwf.Event/1", t, {"kind": kind, "trial": trial, "action": action, "detail": None})

    event("trial_start", start_ns)
    event("action_start", start_ns + 1, "push")
    for i in range(10):
        writer.put(f"pwf/{RIG}/arm/state", "pwf.ArmState/1", start_ns + 10 + i * 100, arm_state(0.1 - i * 0.001))
    for i in range(4):
        first = start_ns // 1_000_000 + i * 10
        writer.put(f"pwf/{RIG}/mic-board/audio", "pwf.AudioChunk/1", start_ns + 20 + i * 200, chunk(first, [i / 10] * 10))
    event("action_end", start_ns + 2_000, "push")
    event("trial_end", start_ns + 2_001)


@pytest.fixture
def split_recording(tmp_path) -> Path:
    """Two trials across a recording split in two files, with the arm's
    clock measured 1 s ahead of the recorder's."""
    first = RecordingWriter(tmp_path / "run.mcap")
    first.manifest("conductor", [f"pwf/{RIG}/events"])
    first.put(f"pwf/{RIG}/recorder/clock_offsets", "pwf.ClockOffset/1", 10 * SECOND,
              {"agent": "arm", "offset_ns": SECOND, "rtt_ns": 1000, "exchanges": 8})
    play_trial(first, "apple/s01/t0", "apple", 100 * SECOND)
    first.close()
    second = RecordingWriter(tmp_path / "run-001.mcap")
    play_trial(second, "carrot/s01/t0", "carrot", 200 * SECOND)
    second.close()
    return tmp_path / "run.mcap"
