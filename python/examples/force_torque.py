"""A force-torque sensor as a Python pwf agent: a message type of its own
(pwf.Wrench/1), one lossless 500 Hz stream on its own clock.

By hand: `PWF_RIG=lab1 PWF_MODE=client PWF_CONNECT=tcp/127.0.0.1:7447 python
force_torque.py`. From a rig file:
`ft = { kind = "exec", command = ["python3", "force_torque.py"] }`.
"""

import math
import time

import pwf

RATE_HZ = 500
WRENCH = {  # the JSON Schema of one body, written into recordings
    "type": "object",
    "required": ["force_n", "torque_nm"],
    "properties": {
        "force_n": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
        "torque_nm": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
    },
}


def capture(wrench: pwf.Stream, stopping) -> None:
    """Reads the sensor (here, a 1 Hz wobble on gravity) at its rate."""
    period_ns, next_ns = 1_000_000_000 // RATE_HZ, time.time_ns()
    while not stopping.is_set():
        t_ns = pwf.now_ns()
        wobble = math.sin(t_ns * 1e-9 * math.tau)
        wrench.publish(t_ns, {"force_n": [0.0, 0.0, -9.81 + wobble], "torque_nm": [0.0, 0.02 * wobble, 0.0]})
        next_ns += period_ns
        time.sleep(max(0, next_ns - time.time_ns()) / 1e9)


def main() -> None:
    agent = pwf.Agent(kind="force-torque", backend="example")
    wrench = agent.stream("wrench", "pwf.Wrench/1", rate_hz=RATE_HZ, units="N, N·m", body_schema=WRENCH)
    agent.serve(lambda stopping: capture(wrench, stopping))


if __name__ == "__main__":
    pwf.run(main)
