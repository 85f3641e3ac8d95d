"""A pwf recording as a Rerun recording (``.rrd``), with what Rerun's own
MCAP loader leaves out.

Rerun opens a pwf ``.mcap`` as it is and shows its Foxglove views: the
overhead and side images, depth, the arm's pose and the events. What it
cannot do with them is play or plot the audio (``foxglove.RawAudio``) or
plot the joints (``foxglove.JointStates``). This writes every stream in
Rerun's own archetypes instead, on one timeline, ``capture_time``: each
sample's capture time on the recorder's clock (aligned, as
:meth:`pwf.Recording.messages` aligns it), so streams of different
machines line up.

- ``<camera>/<stream>``: ``EncodedImage`` (JPEG, as recorded),
  ``DepthImage`` (16-bit millimetres, PNG or raw) or ``Image`` (other
  colour);
- ``<arm>/ee``: ``Transform3D``, the end effector in the board frame;
  ``<arm>/joint_position``, ``joint_velocity``, ``joint_torque``,
  ``wrench``, ``gripper_width``, ``gripper_force``: ``Scalars``;
- ``<mic>/audio``: each trial's sound as a WAV ``AssetAudio`` at the
  trial's start (Rerun plays no PCM stream), and ``<mic>/loudness``, the
  RMS of each chunk in dBFS, as ``Scalars``;
- ``events``: ``TextLog``.

Needs ``rerun-sdk`` (``pip install 'pwf[rerun]'``)::

    python -m pwf.rrd run.mcap run.rrd
"""

from __future__ import annotations

import bisect
import io
import os
import sys
import wave
from collections import defaultdict

import numpy as np

from .envelope import PwfError, Sample
from .recording import Recording, audio, image

TIMELINE = "capture_time"
"""The one timeline: capture time on the recorder's clock."""

ARM_SCALARS = (
    "joint_position_rad",
    "joint_velocity_rad_s",
    "joint_torque_nm",
    "wrench",
    "gripper_width_m",
    "gripper_force_n",
)
"""The arm state's fields plotted, each an entity of its own."""

BATCH = 10_000
"""Rows of a plotted stream sent at once: memory stays bounded however
long the recording."""

def _rerun():
    try:
        import rerun
    except ImportError:
        raise PwfError("writing .rrd needs rerun-sdk: pip install 'pwf[rerun]'") from None
    return rerun


def _entity(topic: str) -> str:
    """``pwf/<rig>/<agent>/<stream>`` as ``<agent>/<stream>``."""
    return "/".join(topic.split("/")[2:])


class _Columns:
    """Rows of one entity's columns, sent in batches on the timeline."""

    def __init__(self, rr, stream, entity: str, make):
        self._rr, self._stream, self._entity, self._make = rr, stream, entity, make
        self._times: list[int] = []
        self._rows: list = []

    def add(self, t_ns: int, row) -> None:
        self._times.append(t_ns)
        self._rows.append(row)
        if len(self._rows) >= BATCH:
            self.flush()

    def flush(self) -> None:
        if not self._rows:
            return
        times = np.asarray(self._times, "int64").astype("datetime64[ns]")
        self._stream.send_columns(
            self._entity,
            indexes=[self._rr.TimeColumn(TIMELINE, timestamp=times)],
            columns=self._make(self._rows),
        )
        self._times, self._rows = [], []


def _wav(samples: np.ndarray, rate: int) -> bytes:
    """float32 frames in [-1, 1] as a 16-bit WAV file."""
    pcm = (np.clip(samples, -1.0, 1.0) * 32767).astype("<i2")
    out = io.BytesIO()
    with wave.open(out, "wb") as w:
        w.setnchannels(samples.shape[1] if samples.ndim > 1 else 1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm.tobytes())
    return out.getvalue()


def write_rrd(recording: str | os.PathLike, out: str | os.PathLike) -> dict[str, int]:
    """Writes ``recording`` (split files included) as the Rerun recording
    ``out``; returns how many rows went to each entity (an arm's state
    counts once, on ``<arm>/ee``)."""
    rr = _rerun()
    source = Recording(recording)
    stream = rr.RecordingStream("pwf", recording_id=str(source.files[0].resolve()))
    stream.save(out)
    counts: dict[str, int] = defaultdict(int)
    columns: dict[str, _Columns] = {}

    def plotted(entity: str, make) -> _Columns:
        if entity not in columns:
            columns[entity] = _Columns(rr, stream, entity, make)
        return columns[entity]

    def scalars(rows):
        return rr.Scalars.columns(scalars=np.asarray(rows, "float64"))

    def poses(rows):
        return rr.Transform3D.columns(
            translation=np.asarray([r[0] for r in rows], "float64"),
            quaternion=np.asarray([r[1] for r in rows], "float64"),
        )

    def at(t_ns: int) -> None:
        stream.set_time(TIMELINE, timestamp=np.datetime64(t_ns, "ns"))

    trials = source.trials(aligned=True)
    starts = [t.start_ns for t in trials]
    # Each trial's chunks of each microphone, played back as one WAV once
    # the recording has moved two trials on (a recovered chunk may come late).
    trial_chunks: dict[tuple[str, int], list[Sample]] = defaultdict(list)

    def play(topic: str, trial: int) -> None:
        sound = audio(trial_chunks.pop((topic, trial)))
        if sound.samples.size:
            mic = _entity(topic).rsplit("/", 1)[0]
            at(sound.t_ns)
            wav = _wav(sound.samples, sound.sample_rate_hz)
            stream.log(f"{mic}/audio", rr.AssetAudio(contents=wav, media_type="audio/wav"))
            counts[f"{mic}/audio"] += 1

    for m in source.messages(aligned=True):
        entity = _entity(m.topic)
        if m.schema == "pwf.Image/1":
            at(m.t_ns)
            if m.body["encoding"] == "jpeg":
                stream.log(entity, rr.EncodedImage(contents=m.body["data"], media_type="image/jpeg"))
            else:
                pixels = image(m.body)
                if pixels.dtype == np.uint16:
                    stream.log(entity, rr.DepthImage(pixels, meter=1000.0))
                else:
                    stream.log(entity, rr.Image(pixels))
        elif m.schema == "pwf.ArmState/1":
            arm = entity.rsplit("/", 1)[0]
            pose = (m.body["ee_position_m"], m.body["ee_orientation_xyzw"])
            entity = f"{arm}/ee"
            plotted(entity, poses).add(m.t_ns, pose)
            for field in ARM_SCALARS:
                value = m.body[field]
                plotted(f"{arm}/{field}", scalars).add(m.t_ns, value if isinstance(value, list) else [value])
        elif m.schema == "pwf.AudioChunk/1":
            mic = entity.rsplit("/", 1)[0]
            chunk = Sample(m.seq, m.t_ns, m.body)
            sound = audio([chunk]).samples
            rms = float(np.sqrt(np.mean(np.square(sound)))) if sound.size else 0.0
            entity = f"{mic}/loudness"
            plotted(entity, scalars).add(m.t_ns, [20 * np.log10(max(rms, 1e-6))])
            trial = bisect.bisect_right(starts, m.t_ns) - 1
            if trial >= 0 and trials[trial].contains(m.t_ns):
                trial_chunks[(m.topic, trial)].append(chunk)
                for topic, older in [k for k in trial_chunks if k[1] < trial - 1]:
                    play(topic, older)
        elif m.schema == "pwf.Event/1":
            at(m.t_ns)
            labels, action = m.body.get("trial") or {}, m.body.get("action")
            words = [m.body["kind"], labels.get("id"), action, m.body.get("detail")]
            stream.log(entity, rr.TextLog(" ".join(str(w) for w in words if w)))
        else:
            continue
        counts[entity] += 1
    for batch in columns.values():
        batch.flush()
    for topic, trial in sorted(trial_chunks):
        play(topic, trial)
    stream.flush()
    return dict(counts)


def main(argv: list[str] | None = None) -> int:
    """``python -m pwf.rrd RECORDING.mcap OUT.rrd``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m pwf.rrd RECORDING.mcap OUT.rrd", file=sys.stderr)
        return 2
    try:
        counts = write_rrd(args[0], args[1])
    except (PwfError, OSError) as e:
        print(f"pwf.rrd: {e}", file=sys.stderr)
        return 1
    print(f"wrote {args[1]}: " + ", ".join(f"{entity} {n}" for entity, n in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
