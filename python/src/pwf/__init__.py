"""pwf for Python: read pwf recordings, tap a live rig, and write agents
that join it.

- :class:`Recording` reads a recording (split files included): its trials
  with their labels, and any stream as a pandas table or numpy arrays.
- :class:`Rig` looks at a live rig: its agents, their manifests, their
  samples as they come, commands and the emergency stop.
- :class:`Agent` joins a rig as an agent of its own, with any message type.
- :class:`TrialDataset` serves a recording's trials to PyTorch.
"""

from .agent import Agent, Goal, Stream, now_ns, run
from .clock import ClockOffsets
from .connect import Connection
from .dataset import TrialDataset
from .envelope import PwfError, Sample, decode_sample, encode_sample, schema_name
from .live import LiveSample, Rig, Tap
from .recording import Audio, Message, Recording, Trial, TrialData, audio, image, recording_files, table

__version__ = "0.1.0"

__all__ = [
    "Agent",
    "Audio",
    "ClockOffsets",
    "Connection",
    "Goal",
    "LiveSample",
    "Message",
    "PwfError",
    "Recording",
    "Rig",
    "Sample",
    "Stream",
    "Tap",
    "Trial",
    "TrialData",
    "TrialDataset",
    "audio",
    "decode_sample",
    "encode_sample",
    "image",
    "now_ns",
    "recording_files",
    "run",
    "schema_name",
    "table",
]
