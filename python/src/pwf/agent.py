"""Agents in Python: a lab's own sensor or driver joins a pwf rig.

An :class:`Agent` holds one Zenoh session on the rig and does what the
contract in ``docs/agent-contract.md`` asks of every agent: it answers
``@info`` with its manifest (streams, live counters, JSON Schemas), ``@time``
with its clock, and ``@cmd`` with ``Status``, goals, ``Cancel``, ``Stop`` and
``Resume``; it declares its liveliness token once all of that is served; it
publishes each stream's samples in pwf's envelope through zenoh-ext's
advanced publisher, so the recorder recovers any it missed; and on SIGTERM
it lingers a second after the last sample, then leaves.

Goals (``Skill``, ``Capture``) are run by the function given to
:meth:`Agent.on_goal`, each on a thread of its own, and answered at once as
running. A goal asked again is answered from the agent's book and never run
twice. ``Cancel`` and ``Stop`` mark the goal over at once and set its
:attr:`Goal.halted`, which the goal's code must watch: that is where a real
driver stops its motion (``Stop`` also calls the :meth:`Agent.on_stop` hook
first, for a hardware stop).
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cbor2
import zenoh
import zenoh.ext

from .connect import Connection, agent_name_from_env
from .envelope import (
    PwfError,
    check_agent_name,
    control_key,
    encode_sample,
    encoding_of,
    liveliness_key,
    parse_schema_name,
    sample_json_schema,
    stream_key,
)

#: Seconds of history each stream keeps for late or lossy subscribers.
HISTORY_S = 10.0
#: Fewest samples of history a stream keeps, whatever its rate.
MIN_HISTORY_SAMPLES = 256
#: Most samples of history a stream keeps, whatever its rate.
MAX_HISTORY_SAMPLES = 10_000
#: Period of the sample-miss heartbeat, s: a subscriber learns of a lost
#: last sample within it.
MISS_HEARTBEAT_S = 0.5
#: How long a closing agent stays up after its last sample, s: two
#: heartbeats, for a subscriber to notice and recover what it missed.
CLOSE_LINGER_S = 2 * MISS_HEARTBEAT_S
#: Goals remembered for answering duplicates; older ones are forgotten.
REMEMBERED_GOALS = 4096
#: How soon every agent answers ``Stop``, ms (``STOP_ANSWER_WITHIN_MS``).
STOP_ANSWER_WITHIN_MS = 250

_INFO = "pwf.AgentInfo/1"
_CLOCK = "pwf.ClockReading/1"
_REPLY = "pwf.CommandReply/1"
_GOAL_COMMANDS = ("skill", "capture")
_VERSION = "0.1.0"


def now_ns() -> int:
    """The agent's capture clock: ns since the UNIX epoch."""
    return time.time_ns()


class Stream:
    """One stream of samples of one type, on ``pwf/<rig>/<agent>/<name>``."""

    def __init__(self, publisher: Any, key: str, info: dict):
        self._publisher = publisher
        self.key = key
        self.info = info
        """Its manifest entry; `published` is filled in when asked."""
        self._seq = 0
        self._lock = threading.Lock()

    @property
    def published(self) -> int:
        """Samples published so far."""
        return self._seq

    def publish(self, t_ns: int, body: Any) -> None:
        """Publishes one sample captured at ``t_ns``, with the next ``seq``.
        A lossless stream blocks while the network is congested."""
        with self._lock:
            self._publisher.put(encode_sample(self._seq, t_ns, body))
            self._seq += 1


@dataclass
class Goal:
    """One goal under way: what was asked, and whether it must halt."""

    id: str
    command: dict
    """The command as sent: ``{"command": "skill", "action": …, "trial": …}``."""
    halted: threading.Event = field(default_factory=threading.Event)
    """Set by ``Cancel`` or ``Stop``: halt the motion now."""

    def wait(self, seconds: float) -> bool:
        """Sleeps up to ``seconds``; True if the goal was halted meanwhile."""
        return self.halted.wait(seconds)


class GoalBook:
    """How each goal stands, so that a goal asked again is answered from
    its first execution; and the stop latch, which refuses new goals."""

    def __init__(self) -> None:
        self._statuses: OrderedDict[str, dict] = OrderedDict()
        self._running: dict[str, Goal] = {}
        self.stopped = False
        self.lock = threading.Lock()

    def get(self, goal: str) -> dict | None:
        """The status of ``goal``, if it was given here."""
        return self._statuses.get(goal)

    def record(self, status: dict) -> None:
        """Records a goal's status, forgetting the oldest beyond
        :data:`REMEMBERED_GOALS`."""
        self._statuses[status["goal"]] = status
        self._statuses.move_to_end(status["goal"])
        while len(self._statuses) > REMEMBERED_GOALS:
            forgotten, _ = self._statuses.popitem(last=False)
            self._running.pop(forgotten, None)

    def start(self, goal: Goal) -> None:
        """Records ``goal`` as running."""
        self._running[goal.id] = goal
        self.record(_goal_status(goal.id, "running"))

    def finish(self, goal: str, state: str, detail: str | None = None) -> None:
        """Ends ``goal`` in ``state`` now, unless it is over already (a
        cancel or stop ended it first)."""
        status = self._statuses.get(goal)
        running = self._running.pop(goal, None)
        if status is None or status["state"] != "running":
            return
        if running is not None and state in ("cancelled", "stopped"):
            running.halted.set()
        self.record(_goal_status(goal, state, end_ns=now_ns(), detail=detail))

    def halt_all(self, state: str) -> None:
        """Ends every running goal in ``state``."""
        for goal in list(self._running):
            self.finish(goal, state)


def _goal_status(
    goal: str, state: str, expected_end_ns: int | None = None, end_ns: int | None = None, detail: str | None = None
) -> dict:
    return {"goal": goal, "state": state, "expected_end_ns": expected_end_ns, "end_ns": end_ns, "detail": detail}


def _reply(ok: bool, detail: str | None = None, end_ns: int | None = None, counts: dict | None = None) -> dict:
    return {"ok": ok, "end_ns": end_ns, "counts": counts or {}, "detail": detail}


def _of_goal(status: dict) -> dict:
    return {**_reply(status["state"] != "failed", status["detail"], status["end_ns"]), "goal": status}


class Agent:
    """One agent on the rig; see the module's docs.

    ``name`` defaults to the rig file's name for it (``PWF_AGENT``), and
    ``connection`` to the one ``pwf rig up`` hands it (``PWF_*``)."""

    def __init__(
        self,
        name: str | None = None,
        kind: str = "sensor",
        backend: str = "python",
        connection: Connection | None = None,
    ):
        self.connection = connection or Connection.from_env()
        self.rig = self.connection.rig
        self.name = check_agent_name(name or agent_name_from_env("python-agent"))
        self.kind, self.backend = kind, backend
        self.session = self.connection.open()
        self.calibration: dict[str, str] = {}
        self._streams: list[Stream] = []
        self._goals = GoalBook()
        self._run_goal: Callable[[Goal], None] | None = None
        self._stop_hook: Callable[[], None] | None = None
        self._token = None
        self._shutdown = threading.Event()
        # Each answers on its own key, not the query's: one query to
        # `pwf/<rig>/*/@cmd` (the emergency stop) tells the agents apart so.
        self._keys = {c: control_key(self.rig, self.name, c) for c in ("info", "time", "cmd")}
        self._queryables = [
            self.session.declare_queryable(self._keys["info"], self._answer_info),
            self.session.declare_queryable(self._keys["time"], self._answer_time),
            self.session.declare_queryable(self._keys["cmd"], self._answer_command),
        ]

    def stream(
        self,
        name: str,
        schema: str,
        *,
        rate_hz: float,
        units: str = "",
        lossless: bool = True,
        body_schema: dict | None = None,
    ) -> Stream:
        """Declares a stream of samples of ``schema`` (``pwf.<Type>/<major>``),
        described by the JSON Schema ``body_schema`` of one body, which the
        recorder writes into the file for a type pwf does not know. Lossless
        streams are reliable and block rather than drop."""
        parse_schema_name(schema)
        key = stream_key(self.rig, self.name, name)
        history = min(max(int(rate_hz * HISTORY_S + 0.999), MIN_HISTORY_SAMPLES), MAX_HISTORY_SAMPLES)
        publisher = zenoh.ext.declare_advanced_publisher(
            self.session,
            key,
            encoding=zenoh.Encoding(encoding_of(schema)),
            reliability=zenoh.Reliability.RELIABLE,
            congestion_control=zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP,
            cache=zenoh.ext.CacheConfig(history),
            sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=MISS_HEARTBEAT_S, sporadic_heartbeat=None),
            publisher_detection=True,
        )
        info = {
            "key": key,
            "schema": schema,
            "rate_hz": float(rate_hz),
            "units": units,
            "lossless": lossless,
            "published": 0,
            "json_schema": sample_json_schema(schema, body_schema),
        }
        stream = Stream(publisher, key, info)
        self._streams.append(stream)
        return stream

    def on_goal(self, run: Callable[[Goal], None]) -> Callable[[Goal], None]:
        """Takes goals (``Skill``, ``Capture``): ``run(goal)`` carries one
        out on a thread of its own and returns when it is done, or raises
        to fail it. It must watch ``goal.halted``. Usable as a decorator."""
        self._run_goal = run
        return run

    def on_stop(self, hook: Callable[[], None]) -> Callable[[], None]:
        """A hook that halts the hardware on ``Stop``, before the agent
        answers; it must return well within :data:`STOP_ANSWER_WITHIN_MS`."""
        self._stop_hook = hook
        return hook

    def serve(self, capture: Callable[[threading.Event], None] | None = None) -> None:
        """Announces the agent and serves it until SIGTERM or SIGINT, with
        ``capture(stopping)``, the loop that publishes, on a thread: it
        should return once ``stopping`` is set. A capture that returns early
        leaves the agent up, answering ``Status``; one that raises ends it,
        and ``serve`` raises the error. Call it from the main thread."""
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, lambda *_: self._shutdown.set())
        failure: list[BaseException] = []

        def capturing() -> None:
            try:
                capture(self._shutdown)
            except BaseException as e:  # handed to the main thread
                failure.append(e)
                self._shutdown.set()

        self._token = self.session.liveliness().declare_token(liveliness_key(self.rig, self.name))
        thread = threading.Thread(target=capturing, name="capture", daemon=True) if capture else None
        if thread:
            thread.start()
        while not self._shutdown.wait(0.2):
            pass
        if thread:
            thread.join(timeout=5)
        self.close()
        if failure:
            raise PwfError(f"{self.name}: capture failed: {failure[0]}") from failure[0]

    def close(self) -> None:
        """Lingers :data:`CLOSE_LINGER_S` after the last sample, so that the
        recorder recovers any it missed, then leaves the rig."""
        if self._streams:
            time.sleep(CLOSE_LINGER_S)
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self.session.close()

    def status(self) -> dict:
        """The answer to ``Status``: each stream's published count."""
        return _reply(True, counts={s.key: s.published for s in self._streams})

    def manifest(self) -> dict:
        """The agent's manifest, with its live counters."""
        return {
            "name": self.name,
            "kind": self.kind,
            "backend": self.backend,
            "version": _VERSION,
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "session": str(self.session.info.zid()),
            "streams": [{**s.info, "published": s.published} for s in self._streams],
            "calibration": dict(self.calibration),
        }

    def _answer_info(self, query: zenoh.Query) -> None:
        payload = encode_sample(0, now_ns(), self.manifest())
        query.reply(self._keys["info"], payload, encoding=zenoh.Encoding(encoding_of(_INFO)))

    def _answer_time(self, query: zenoh.Query) -> None:
        received = now_ns()
        reading = {"received_ns": received, "sent_ns": now_ns()}
        query.reply(self._keys["time"], cbor2.dumps(reading), encoding=zenoh.Encoding(encoding_of(_CLOCK)))

    def _answer_command(self, query: zenoh.Query) -> None:
        try:
            command = cbor2.loads(query.payload.to_bytes()) if query.payload is not None else None
            if not isinstance(command, dict) or not isinstance(command.get("command"), str):
                raise PwfError("a pwf.Command/1 is a CBOR map with a \"command\" tag")
            reply = self.answer(command)
        except Exception as e:  # a bad payload or a handler's failure: refused
            reply = _reply(False, f"{type(e).__name__}: {e}" if not isinstance(e, PwfError) else str(e))
        query.reply(self._keys["cmd"], cbor2.dumps(reply), encoding=zenoh.Encoding(encoding_of(_REPLY)))

    def answer(self, command: dict) -> dict:
        """The reply to one command (a decoded ``pwf.Command/1``)."""
        name = command["command"]
        if name == "status":
            return self.status()
        book = self._goals
        with book.lock:
            if name == "stop":
                if self._stop_hook:
                    self._stop_hook()
                book.stopped = True
                book.halt_all("stopped")
                return _reply(True, end_ns=now_ns())
            if name == "resume":
                book.stopped = False
                return _reply(True, end_ns=now_ns())
            if name in ("result", "cancel"):
                if self._run_goal is None:
                    return _reply(False, "this agent takes no goals")
                status = book.get(command.get("goal", ""))
                if status is None:
                    return _reply(False, f"no goal {command.get('goal')} was given here")
                if name == "cancel":
                    book.finish(status["goal"], "cancelled")
                return _of_goal(book.get(status["goal"]))
            if name in _GOAL_COMMANDS:
                return self._take_goal(command)
        return _reply(False, f"{self.name} does not take {name}")

    def _take_goal(self, command: dict) -> dict:
        """Starts a goal, or answers one asked again from the book."""
        book, goal_id = self._goals, command.get("goal")
        if not isinstance(goal_id, str) or not goal_id:
            return _reply(False, "a goal needs its goal id")
        if self._run_goal is None:
            return _reply(False, "this agent takes no goals")
        if (status := book.get(goal_id)) is not None:
            return _of_goal(status)
        if book.stopped:
            book.record(_goal_status(goal_id, "failed", detail="stopped: send Resume first"))
            return _of_goal(book.get(goal_id))
        goal = Goal(goal_id, command)
        book.start(goal)
        threading.Thread(target=self._carry_out, args=(goal,), name=f"goal {goal_id}", daemon=True).start()
        return _of_goal(book.get(goal_id))

    def _carry_out(self, goal: Goal) -> None:
        try:
            self._run_goal(goal)
            outcome, detail = "succeeded", None
        except Exception as e:  # the goal failed; the book says why
            outcome, detail = "failed", f"{type(e).__name__}: {e}"
        with self._goals.lock:
            self._goals.finish(goal.id, outcome, detail)


def run(main: Callable[[], None]) -> None:
    """Runs an agent's ``main`` as a program: any error becomes one line on
    stderr and exit status 1."""
    import sys

    try:
        main()
    except PwfError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
