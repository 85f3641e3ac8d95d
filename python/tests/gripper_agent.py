"""A gripper as a Python pwf agent that takes goals: each skill closes the
fingers from 80 mm to 0 over 2 s, publishing the width at 100 Hz, and halts
where it is on Cancel or Stop. The commands test drives it from Rust."""

import pwf

OPEN_M, STEPS, PERIOD_S = 0.08, 200, 0.01
SCHEMA = {"type": "object", "properties": {"goal": {"type": "string"}, "run": {"type": "integer"}, "width_m": {"type": "number"}}}


def main() -> None:
    agent = pwf.Agent(kind="gripper", backend="test")
    width = agent.stream("width", "pwf.GripperWidth/1", rate_hz=100, units="m", body_schema=SCHEMA)
    runs = []

    @agent.on_goal
    def close(goal: pwf.Goal) -> None:
        runs.append(goal.id)
        for step in range(STEPS + 1):
            width.publish(pwf.now_ns(), {"goal": goal.id, "run": len(runs), "width_m": OPEN_M * (1 - step / STEPS)})
            if goal.wait(PERIOD_S):
                return

    agent.serve()


if __name__ == "__main__":
    pwf.run(main)
