"""A live rig from Python: who is on it, what they publish, and their
samples as they come; the same queries ``pwf ls``, ``pwf tap`` and
``pwf stop`` make.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Iterator
from dataclasses import dataclass

import cbor2
import zenoh

from .connect import Connection
from .envelope import ROOT, PwfError, Sample, control_key, decode_sample, encoding_of, schema_of_encoding

_COMMAND = "pwf.Command/1"


@dataclass(frozen=True)
class LiveSample:
    """One sample as it arrived."""

    key: str
    schema: str
    sample: Sample


class Tap:
    """A subscription to live samples, declared when made. Iterating it
    yields :class:`LiveSample`; a payload that is not a pwf sample raises,
    naming its key."""

    def __init__(self, session: zenoh.Session, key_expr: str, timeout_s: float | None):
        self._samples: queue.Queue = queue.Queue()
        self._timeout_s = timeout_s
        self._subscriber = session.declare_subscriber(key_expr, self._samples.put)

    def __enter__(self) -> Tap:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def close(self) -> None:
        """Ends the subscription."""
        self._subscriber.undeclare()

    def __iter__(self) -> Iterator[LiveSample]:
        while True:
            try:
                sample = self._samples.get(timeout=self._timeout_s)
            except queue.Empty:
                return
            key = str(sample.key_expr)
            try:
                schema = schema_of_encoding(str(sample.encoding))
                decoded = decode_sample(sample.payload.to_bytes())
            except PwfError as e:
                raise PwfError(f"{key}: {e}") from None
            yield LiveSample(key, schema, decoded)


class Rig:
    """A session on a live rig, for looking at it: a laptop's view."""

    def __init__(self, connection: Connection):
        self.connection = connection
        self.rig = connection.rig
        self.session = connection.open()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def close(self) -> None:
        """Leaves the rig."""
        self.session.close()

    def agents(self, timeout_s: float = 2.0) -> list[str]:
        """The agents that hold a liveliness token now, by name."""
        prefix = f"{ROOT}/{self.rig}/@live/"
        replies = self.session.liveliness().get(prefix + "*", timeout=timeout_s)
        names = {str(r.ok.key_expr)[len(prefix):] for r in replies if r.ok is not None}
        return sorted(names)

    def info(self, agent: str, timeout_s: float = 2.0) -> dict:
        """``agent``'s manifest: its streams and their counters."""
        sample = self._ask(agent, "info", None, timeout_s)
        return decode_sample(sample.payload.to_bytes()).body

    def command(self, agent: str, command: dict, timeout_s: float = 5.0) -> dict:
        """Sends ``command`` (a ``pwf.Command/1`` such as ``{"command":
        "status"}``) to ``agent`` and returns its reply."""
        sample = self._ask(agent, "cmd", command, timeout_s)
        return cbor2.loads(sample.payload.to_bytes())

    def stop(self, timeout_s: float = 1.0) -> dict[str, dict]:
        """The emergency stop: sends ``Stop`` to every live agent at once;
        each agent's reply, or ``None`` for one that did not answer."""
        targets = self.agents()
        replies = {}
        payload = cbor2.dumps({"command": "stop"})
        pending = {
            agent: self.session.get(
                control_key(self.rig, agent, "cmd"),
                payload=payload,
                encoding=zenoh.Encoding(encoding_of(_COMMAND)),
                timeout=timeout_s,
            )
            for agent in targets
        }
        for agent, handler in pending.items():
            answers = [r.ok for r in handler if r.ok is not None]
            replies[agent] = cbor2.loads(answers[0].payload.to_bytes()) if answers else None
        return replies

    def tap(self, key_expr: str | None = None, timeout_s: float | None = None) -> Tap:
        """Subscribes to ``key_expr`` (default: the whole rig's data) at
        once; iterate the :class:`Tap` for the samples, decoded, as they
        come, until ``timeout_s`` passes without one (or forever)."""
        return Tap(self.session, key_expr or f"{ROOT}/{self.rig}/**", timeout_s)

    def _ask(self, agent: str, control: str, command: dict | None, timeout_s: float) -> zenoh.Sample:
        key = control_key(self.rig, agent, control)
        options = {"timeout": timeout_s}
        if command is not None:
            options.update(payload=cbor2.dumps(command), encoding=zenoh.Encoding(encoding_of(_COMMAND)))
        started = time.monotonic()
        for reply in self.session.get(key, **options):
            if reply.ok is not None:
                return reply.ok
            raise PwfError(f"{key}: {reply.err.payload.to_string()}")
        raise PwfError(f"{key}: no answer within {time.monotonic() - started:.1f} s")
