"""The Python agent's command handling: goals run once, cancel and stop
halt them, and Status counts what was published. The agent's session is a
peer that listens on loopback only and finds nobody."""

import threading

import pytest

import pwf


@pytest.fixture
def agent():
    connection = pwf.Connection(rig="lab1", mode="peer", listen=["tcp/127.0.0.1:0"])
    agent = pwf.Agent("gripper", kind="gripper", connection=connection)
    yield agent
    agent.session.close()


def skill(goal: str) -> dict:
    return {"command": "skill", "action": "grasp", "trial": {}, "start_ns": 0, "goal": goal}


def moving(agent):
    """Registers a goal that moves until halted; returns how often it ran."""
    runs = []
    started = threading.Event()

    @agent.on_goal
    def move(goal: pwf.Goal) -> None:
        runs.append(goal.id)
        started.set()
        goal.wait(10)

    return runs, started


def test_a_goal_asked_twice_runs_once_and_a_cancel_halts_it(agent):
    runs, started = moving(agent)
    first = agent.answer(skill("c/1"))
    assert first["ok"] and first["goal"]["state"] == "running"
    assert started.wait(2)
    assert agent.answer(skill("c/1"))["goal"]["state"] == "running"
    cancelled = agent.answer({"command": "cancel", "goal": "c/1"})
    assert cancelled["goal"]["state"] == "cancelled" and cancelled["goal"]["end_ns"] is not None
    assert agent.answer({"command": "result", "goal": "c/1"})["goal"]["state"] == "cancelled"
    assert agent.answer(skill("c/1"))["goal"]["state"] == "cancelled"
    assert runs == ["c/1"]


def test_a_goal_that_ends_succeeds_and_one_that_raises_fails_with_why(agent):
    @agent.on_goal
    def run(goal: pwf.Goal) -> None:
        if goal.command["action"] == "push":
            raise RuntimeError("no slice on the board")

    agent.answer(skill("c/2"))
    agent.answer({**skill("c/3"), "action": "push"})
    for goal in ("c/2", "c/3"):
        wait_for(lambda goal=goal: agent.answer({"command": "result", "goal": goal})["goal"]["state"] != "running")
    assert agent.answer({"command": "result", "goal": "c/2"})["goal"]["state"] == "succeeded"
    failed = agent.answer({"command": "result", "goal": "c/3"})
    assert not failed["ok"] and failed["goal"]["detail"] == "RuntimeError: no slice on the board"


def test_stop_halts_every_goal_and_refuses_new_ones_until_resume(agent):
    runs, started = moving(agent)
    halted_hardware = []
    agent.on_stop(lambda: halted_hardware.append(True))
    agent.answer(skill("c/4"))
    assert started.wait(2)
    assert agent.answer({"command": "stop"})["ok"]
    assert halted_hardware == [True]
    assert agent.answer({"command": "result", "goal": "c/4"})["goal"]["state"] == "stopped"
    refused = agent.answer(skill("c/5"))
    assert not refused["ok"] and refused["goal"]["detail"] == "stopped: send Resume first"
    agent.answer({"command": "resume"})
    assert agent.answer(skill("c/6"))["goal"]["state"] == "running"
    assert runs[:1] == ["c/4"] and "c/5" not in runs


def test_an_agent_without_goals_refuses_them_and_still_answers_stop(agent):
    assert agent.answer(skill("c/7")) == {"ok": False, "end_ns": None, "counts": {}, "detail": "this agent takes no goals"}
    assert agent.answer({"command": "stop"})["ok"]
    assert agent.answer({"command": "result", "goal": "c/7"})["detail"] == "this agent takes no goals"


def test_status_counts_each_streams_samples(agent):
    stream = agent.stream("width", "pwf.GripperWidth/1", rate_hz=100, body_schema={"type": "number"})
    for i in range(3):
        stream.publish(pwf.now_ns(), 0.08 - i * 0.01)
    assert agent.answer({"command": "status"})["counts"] == {"pwf/lab1/gripper/width": 3}
    (entry,) = agent.manifest()["streams"]
    assert entry["published"] == 3 and entry["schema"] == "pwf.GripperWidth/1" and entry["lossless"]
    assert '"body": {\n      "type": "number"' in entry["json_schema"]


def wait_for(condition, seconds=5.0):
    event = threading.Event()
    for _ in range(int(seconds / 0.01)):
        if condition():
            return
        event.wait(0.01)
    raise AssertionError("timed out")
