"""Capture times of different machines put on one clock.

Each agent stamps capture times on its own machine's clock. The recorder
measures every agent's offset (agent clock minus recorder clock) every few
seconds and records each measurement as a ``pwf.ClockOffset/1`` sample on
``pwf/<rig>/<recorder>/clock_offsets``. To compare streams of different
machines, subtract the agent's offset at that moment, interpolated linearly
between the measurements around it and held before the first and after the
last: the same rule as ``pwf_recorder::offsets::ClockOffsets`` in Rust
(``docs/clocks.md``).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

#: The schema of recorded clock measurements.
CLOCK_OFFSET_SCHEMA = "pwf.ClockOffset/1"


@dataclass(frozen=True)
class Measurement:
    """One measurement of one agent's clock."""

    measured_ns: int
    """When it was made, on the recorder's clock."""
    offset_ns: int
    """Agent clock minus recorder clock."""
    rtt_ns: int
    """Round trip of the exchange: the offset is exact to half of it."""


@dataclass
class ClockOffsets:
    """Every agent's clock measurements, in the order they were made."""

    by_agent: dict[str, list[Measurement]] = field(default_factory=dict)
    # Each series' measured_ns, kept beside it: looked up for every sample.
    _times: dict[str, list[int]] = field(default_factory=dict, repr=False)

    def add(self, measured_ns: int, body: dict) -> None:
        """Adds the body of a ``pwf.ClockOffset/1`` sample stamped ``measured_ns``."""
        agent = body["agent"]
        series = self.by_agent.setdefault(agent, [])
        times = self._times.setdefault(agent, [])
        measurement = Measurement(measured_ns, int(body["offset_ns"]), int(body["rtt_ns"]))
        at = bisect.bisect_right(times, measured_ns)
        series.insert(at, measurement)
        times.insert(at, measured_ns)

    def to_recorder_clock(self, agent: str, t_ns: int) -> int | None:
        """``agent``'s capture time ``t_ns`` on the recorder's clock, or
        ``None`` when the agent was never measured."""
        series = self.by_agent.get(agent)
        if not series:
            return None
        # Where t_ns falls on the recorder's clock, to pick the measurements
        # around it; the offset changes slowly, so one step is enough.
        near = t_ns - series[0].offset_ns
        after = bisect.bisect_right(self._times[agent], near)
        if 0 < after < len(series):
            a, b = series[after - 1], series[after]
            along = (near - a.measured_ns) / (b.measured_ns - a.measured_ns)
            offset = a.offset_ns + _round_half_away((b.offset_ns - a.offset_ns) * along)
        else:
            offset = series[min(after, len(series) - 1)].offset_ns
        return t_ns - offset


def _round_half_away(x: float) -> int:
    """Rounds as Rust's ``f64::round`` does: halves away from zero."""
    return int(math.copysign(math.floor(abs(x) + 0.5), x))
