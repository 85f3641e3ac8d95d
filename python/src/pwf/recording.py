"""Reading pwf recordings: trials with their labels, and every stream's
samples as pandas tables and numpy arrays.

A recording is one MCAP file, or a split one: ``run.mcap`` followed by
``run-001.mcap``, ``run-002.mcap``, … Naming the first file reads them all.
Each pwf channel holds CBOR samples ``{seq, t_ns, body}`` of one schema
``pwf.<Type>/<major>``; ``/foxglove/…`` channels are views of the same data
for Foxglove and are skipped here.

Capture times are read as the agents stamped them, which is how
``pwf features`` reads them (every agent of a simulated rig stamps the one
rig clock). With ``aligned=True``, each agent's times are moved onto the
recorder's clock with the offsets the recording carries (:mod:`pwf.clock`),
which is what streams from machines with different clocks need.

Everything streams: :meth:`Recording.messages` and
:meth:`Recording.iter_trials` read the files once, in order, holding no
more than the trials still open.
"""

from __future__ import annotations

import bisect
import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.reader import make_reader

from .clock import CLOCK_OFFSET_SCHEMA, ClockOffsets
from .envelope import PwfError, Sample, agent_of_key, decode_sample

#: Schemas of the streams a reader most often wants.
ARM_STATE = "pwf.ArmState/1"
AUDIO_CHUNK = "pwf.AudioChunk/1"
IMAGE = "pwf.Image/1"
EVENT = "pwf.Event/1"

#: How far past a trial's end every stream must have moved, in capture time,
#: before :meth:`Recording.iter_trials` hands the trial out: samples the
#: recorder recovered come after later ones, by about a second of real
#: time, which a simulated rig at full speed makes tens of seconds.
RELEASE_AFTER_NS = 60 * 1_000_000_000

_VIEWS = "/foxglove/"
_PUBLISHER = "pwf.publisher"


def recording_files(path: str | os.PathLike) -> list[Path]:
    """The files of the recording at ``path``: it, then its splits
    ``<stem>-001.mcap``, ``<stem>-002.mcap``, … as long as they exist."""
    base = Path(path)
    if not base.is_file():
        raise PwfError(f"{base}: no such recording")
    files = [base]
    while (split := base.with_name(f"{base.stem}-{len(files):03}.mcap")).is_file():
        files.append(split)
    return files


@dataclass(frozen=True)
class Message:
    """One recorded sample, with where it came from."""

    topic: str
    schema: str
    publisher: str
    """The publishing agent instance (its Zenoh session id)."""
    seq: int
    t_ns: int
    """Capture time: as stamped, or on the recorder's clock if aligned."""
    body: Any


@dataclass
class Trial:
    """One trial of the protocol: its labels and when it ran."""

    id: str
    labels: dict
    """The conductor's ``Trial``: food, cooked, slice_type, hardness, …"""
    start_ns: int
    end_ns: int | None = None
    """``None`` if the recording stops before the trial ended."""
    actions: dict[str, tuple[int, int | None]] = field(default_factory=dict)
    """Each action's start and end, by name (``push``, ``grasp``, …)."""

    def contains(self, t_ns: int) -> bool:
        """Whether capture time ``t_ns`` falls within the trial."""
        return self.start_ns <= t_ns and (self.end_ns is None or t_ns <= self.end_ns)


@dataclass
class TrialData:
    """A trial with every sample captured during it, by topic."""

    trial: Trial
    samples: dict[str, list[Sample]]
    schemas: dict[str, str] = field(default_factory=dict)
    """The schema of each topic read."""

    def topics(self, schema: str) -> list[str]:
        """The topics of this trial's data that carry ``schema``."""
        return sorted(t for t, s in self.schemas.items() if s == schema)

    def table(self, topic: str) -> pd.DataFrame:
        """The samples of ``topic`` as a table (see :func:`table`)."""
        return table(self.samples.get(topic, []))

    def arm(self, topic: str | None = None) -> pd.DataFrame:
        """The arm's states during the trial; ``topic`` picks one arm when
        the rig has several."""
        return self.table(topic or self._only(ARM_STATE))

    def audio(self, topic: str) -> Audio:
        """The microphone ``topic``'s sound during the trial."""
        return audio(self.samples.get(topic, []))

    def images(self, topic: str) -> list[tuple[int, np.ndarray]]:
        """The frames of camera ``topic`` (colour or depth), decoded, with
        their capture times."""
        return [(s.t_ns, image(s.body)) for s in self.samples.get(topic, [])]

    def _only(self, schema: str) -> str:
        topics = self.topics(schema)
        if len(topics) != 1:
            raise PwfError(f"trial {self.trial.id}: {len(topics)} topics carry {schema}; name one")
        return topics[0]


@dataclass
class Audio:
    """Consecutive audio frames of one microphone."""

    sample_rate_hz: int
    first_frame: int
    """Index in the stream of ``samples[0]``."""
    t_ns: int | None
    """Capture time of ``samples[0]``."""
    samples: np.ndarray
    """float32 in [-1, 1], shape (frames, channels)."""
    gaps: int
    """Frames missing between chunks (not filled in)."""


class Recording:
    """A pwf recording, split files included; see the module's docs."""

    def __init__(self, path: str | os.PathLike):
        self.files = recording_files(path)
        self.metadata: dict[str, dict[str, str]] = {}
        self._topics: dict[str, dict] = {}
        for file in self.files:
            with open(file, "rb") as f:
                reader = make_reader(f)
                try:
                    summary = reader.get_summary()
                    for record in reader.iter_metadata():
                        self.metadata.setdefault(record.name, {}).update(record.metadata)
                except Exception as e:
                    raise PwfError(f"{file}: not a complete MCAP file ({e})") from None
                if summary is None:
                    raise PwfError(f"{file}: the MCAP file has no summary; it was not closed")
                counts = summary.statistics.channel_message_counts if summary.statistics else {}
                for channel_id, channel in summary.channels.items():
                    if channel.topic.startswith(_VIEWS):
                        continue
                    schema = summary.schemas.get(channel.schema_id)
                    entry = self._topics.setdefault(
                        channel.topic, {"schema": schema.name if schema else "", "messages": 0}
                    )
                    entry["messages"] += counts.get(channel_id, 0)
        self._offsets: ClockOffsets | None = None

    @property
    def topics(self) -> dict[str, dict]:
        """Every pwf topic: its ``schema`` and how many ``messages`` it holds."""
        return self._topics

    @property
    def manifests(self) -> dict[str, dict]:
        """Each recorded agent's manifest (``pwf.AgentInfo/1``), by name."""
        prefix = "pwf.agent."
        return {
            name[len(prefix):]: json.loads(record["manifest"])
            for name, record in self.metadata.items()
            if name.startswith(prefix) and "manifest" in record
        }

    @property
    def stats(self) -> dict[str, dict]:
        """The recorder's counters per stream: received, missed, malformed, …"""
        return {key: json.loads(value) for key, value in self.metadata.get("pwf.stats", {}).items()}

    @property
    def clock_offsets(self) -> ClockOffsets:
        """Every agent's clock measurements that the recording carries."""
        if self._offsets is None:
            offsets = ClockOffsets()
            topics = [t for t, e in self._topics.items() if e["schema"] == CLOCK_OFFSET_SCHEMA]
            for m in self._read(topics, aligned=False):
                offsets.add(m.t_ns, m.body)
            self._offsets = offsets
        return self._offsets

    def messages(self, topics: Iterable[str] | None = None, aligned: bool = False) -> Iterator[Message]:
        """Every sample of ``topics`` (default: all), file after file."""
        wanted = list(self._topics) if topics is None else list(topics)
        unknown = [t for t in wanted if t not in self._topics]
        if unknown:
            raise PwfError(f"the recording has no topic {unknown[0]!r}; it has {sorted(self._topics)}")
        return self._read(wanted, aligned)

    def samples(self, topic: str, aligned: bool = False) -> list[Sample]:
        """Every sample of ``topic``, in file order."""
        return [Sample(m.seq, m.t_ns, m.body) for m in self.messages([topic], aligned)]

    def table(self, topic: str, aligned: bool = False) -> pd.DataFrame:
        """Every sample of ``topic`` as a table (see :func:`table`)."""
        return table(self.samples(topic, aligned))

    def trials(self, aligned: bool = False) -> list[Trial]:
        """The trials the conductor ran, in order, from its events."""
        trials: dict[str, Trial] = {}
        events = [t for t, e in self._topics.items() if e["schema"] == EVENT]
        for m in self._read(events, aligned):
            labels, action = m.body.get("trial"), m.body.get("action")
            kind = m.body["kind"]
            if labels is None:
                continue
            trial = trials.setdefault(labels["id"], Trial(labels["id"], labels, m.t_ns))
            if kind == "trial_start":
                trial.start_ns = m.t_ns
            elif kind == "trial_end":
                trial.end_ns = m.t_ns
            elif kind == "action_start" and action:
                trial.actions[action] = (m.t_ns, None)
            elif kind == "action_end" and action:
                start = trial.actions.get(action, (m.t_ns, None))[0]
                trial.actions[action] = (start, m.t_ns)
        return sorted(trials.values(), key=lambda t: t.start_ns)

    def trial_table(self) -> pd.DataFrame:
        """One row per trial: its id, labels, start and end."""
        rows = [{**t.labels, "start_ns": t.start_ns, "end_ns": t.end_ns} for t in self.trials()]
        return pd.DataFrame(rows)

    def iter_trials(self, topics: Iterable[str] | None = None, aligned: bool = False) -> Iterator[TrialData]:
        """Each trial with the samples of ``topics`` (default: every data
        topic) captured during it, in one pass over the files.

        Samples are in the file in the order they arrived, and one the
        recorder recovered arrives after later ones of its stream. So a
        trial is handed out once every topic has moved
        :data:`RELEASE_AFTER_NS` of capture time past its end (or has no
        messages left); a sample that still falls in a trial handed out
        raises :class:`PwfError` rather than go missing."""
        trials = self.trials(aligned)
        if topics is None:
            topics = [t for t, e in self._topics.items() if e["schema"] not in (EVENT, CLOCK_OFFSET_SCHEMA)]
        topics = list(topics)
        schemas = {t: self._topics[t]["schema"] for t in topics}
        left = {t: self._topics[t]["messages"] for t in topics}
        latest = dict.fromkeys(topics, -(2**63))
        gathered = [TrialData(t, {}, schemas) for t in trials]
        starts = [t.start_ns for t in trials]
        released = 0  # gathered[:released] are handed out

        def over(trial: Trial) -> bool:
            if trial.end_ns is None:
                return False
            return all(left[t] == 0 or latest[t] > trial.end_ns + RELEASE_AFTER_NS for t in topics)

        for m in self.messages(topics, aligned):
            left[m.topic] -= 1
            latest[m.topic] = max(latest[m.topic], m.t_ns)
            at = bisect.bisect_right(starts, m.t_ns) - 1
            if at >= 0 and trials[at].contains(m.t_ns):
                if at < released:
                    raise PwfError(
                        f"{m.topic} seq {m.seq}: captured in trial {trials[at].id} but recorded "
                        f"more than {RELEASE_AFTER_NS / 1e9:.0f} s of capture time after its stream moved on"
                    )
                gathered[at].samples.setdefault(m.topic, []).append(Sample(m.seq, m.t_ns, m.body))
            while released < len(gathered) and over(trials[released]):
                yield gathered[released]
                gathered[released] = None  # its samples are the caller's now
                released += 1
        yield from gathered[released:]

    def _read(self, topics: list[str], aligned: bool) -> Iterator[Message]:
        if not topics:
            return
        agent_of = self._agents_of_keys() if aligned else {}
        offsets = self.clock_offsets if aligned else None
        for file in self.files:
            with open(file, "rb") as f:
                for schema, channel, message in make_reader(f).iter_messages(topics=topics):
                    try:
                        sample = decode_sample(message.data)
                    except PwfError as e:
                        raise PwfError(f"{file}: a sample of {channel.topic}: {e}") from None
                    t_ns = sample.t_ns
                    if offsets is not None:
                        agent = agent_of.get(channel.topic) or agent_of_key(channel.topic)
                        moved = offsets.to_recorder_clock(agent, t_ns) if agent else None
                        t_ns = t_ns if moved is None else moved
                    yield Message(
                        channel.topic,
                        schema.name if schema else "",
                        channel.metadata.get(_PUBLISHER, ""),
                        sample.seq,
                        t_ns,
                        sample.body,
                    )

    def _agents_of_keys(self) -> dict[str, str]:
        """Which agent publishes each key, from the manifests: rig-level keys
        such as ``pwf/<rig>/events`` are some agent's too."""
        return {s["key"]: name for name, info in self.manifests.items() for s in info.get("streams", [])}


def table(samples: list[Sample]) -> pd.DataFrame:
    """Samples as a table: ``seq``, ``t_ns``, then each body field as a
    column, a fixed-length list of numbers as one column per element
    (``wrench_0`` … ``wrench_5``), a nested map as ``outer.inner``. It
    serves any type, pwf's own or a third party's."""
    rows = []
    for s in samples:
        row = {"seq": s.seq, "t_ns": s.t_ns}
        _flatten(s.body, "", row)
        rows.append(row)
    return pd.DataFrame(rows)


def _flatten(value: Any, name: str, row: dict) -> None:
    if isinstance(value, dict):
        for key, inner in value.items():
            _flatten(inner, f"{name}.{key}" if name else key, row)
    elif isinstance(value, list) and all(isinstance(v, (int, float)) for v in value):
        for i, v in enumerate(value):
            row[f"{name}_{i}"] = v
    else:
        row[name or "body"] = value


def audio(samples: list[Sample]) -> Audio:
    """Consecutive ``pwf.AudioChunk/1`` samples as one array of frames."""
    chunks = [s.body for s in samples]
    if not chunks:
        return Audio(0, 0, None, np.zeros((0, 0), np.float32), 0)
    rate, channels = chunks[0]["sample_rate_hz"], max(1, chunks[0]["channels"])
    parts, gaps, next_frame = [], 0, chunks[0]["first_frame"]
    for chunk in chunks:
        if chunk["format"] == "f32le":
            part = np.frombuffer(chunk["data"], "<f4")
        elif chunk["format"] == "s16le":
            part = np.frombuffer(chunk["data"], "<i2").astype(np.float32) / 32768.0
        else:
            raise PwfError(f"audio format {chunk['format']!r} is not f32le or s16le")
        gaps += max(0, chunk["first_frame"] - next_frame)
        next_frame = chunk["first_frame"] + len(part) // channels
        parts.append(part)
    frames = np.concatenate(parts).astype(np.float32, copy=False).reshape(-1, channels)
    return Audio(rate, chunks[0]["first_frame"], samples[0].t_ns, frames, gaps)


def image(body: dict) -> np.ndarray:
    """A ``pwf.Image/1`` body as an array: (h, w, 3) uint8 for colour,
    (h, w) uint16 millimetres for depth."""
    width, height, encoding, data = body["width"], body["height"], body["encoding"], body["data"]
    if encoding == "rgb8":
        return np.frombuffer(data, np.uint8).reshape(height, width, 3)
    if encoding == "mono16":
        return np.frombuffer(data, "<u2").reshape(height, width)
    if encoding in ("jpeg", "png"):
        try:
            from PIL import Image as PilImage
        except ImportError:
            raise PwfError(f"decoding {encoding} frames needs Pillow: pip install 'pwf[images]'") from None
        import io

        return np.asarray(PilImage.open(io.BytesIO(data)))
    raise PwfError(f"image encoding {encoding!r} is not jpeg, png, rgb8 or mono16")
