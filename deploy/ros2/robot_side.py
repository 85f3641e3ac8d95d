"""The robot side of pwf's playing protocol on ROS 2: a reference that
runs without ROS, over a simulated arm.

    python robot_side.py --connect tcp/127.0.0.1:7447 [--report FILE]

``pwf agent ros2 --mapping franka.toml`` drives an arm through the
interface of ``pwf_msgs`` (this folder's ``pwf_msgs`` package), under a
namespace (``/pwf_robot``). A lab's robot offers:

- **service ``<ns>/skill``** (``pwf_msgs/srv/Skill``): runs skill ``push``,
  ``reset``, ``grasp`` or ``release`` as goal ``goal_id`` and answers at
  once, accepted or not (and why). A ``goal_id`` asked again gets the
  first answer and never moves the arm twice. A skill while another runs,
  or after a STOP, is refused.
- **service ``<ns>/control``** (``pwf_msgs/srv/Control``): CANCEL a goal,
  STOP every motion (skills refused until RESUME), RESUME. It answers once
  the arm is at rest, within 200 ms for a STOP.
- **topic ``<ns>/skill_status``** (``pwf_msgs/msg/SkillStatus``): each
  goal's state on every change (RUNNING when taken; SUCCEEDED, CANCELLED,
  STOPPED or FAILED with the time the motion ended), and the latest goal's
  again once a second.
- **the arm's state** on franka_ros2's standard topics, stamped with the
  robot's clock: measured joint states and the external wrench (the
  reaction on the hand: food pushing up is +z), the end effector's pose,
  and the gripper's joint states (each finger half the width, half the
  force), as ``franka.toml`` maps them.

The skills are the paper's: push down on the item until 10 N, hold, back
home; reset home; grasp the item at half its height until 60 N; lift to
15 cm and open. This reference carries them out on a kinematic arm (not a
model of the FR3's dynamics) over one item, a linear spring each way:
``--stiffness`` under the push, ``--grip-stiffness`` across the grasp. The
arm's state goes out at ``--rate-hz`` (franka_ros2's 1 kHz), the gripper's
every 10th state. With ``--report`` it writes, per goal, a JSON line of
the arm states it published during it, as pwf's ``ArmState`` would hold
them: pwf's tests compute the proprioceptive features from these and from
the recording, and ask for the same numbers.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros2_zenoh import Node, session_config  # noqa: E402

RUNNING, SUCCEEDED, CANCELLED, STOPPED, FAILED = range(5)
CANCEL, STOP, RESUME = 1, 2, 3
JOINTS = [f"fr3_joint{j}" for j in range(1, 8)]
FINGERS = ["fr3_finger_joint1", "fr3_finger_joint2"]
#: Hand speeds, m/s: between poses, finding the item, pressing, closing.
FAST, APPROACH, PRESS, CLOSE = 0.1, 0.02, 0.005, 0.02
#: The skills' targets: the paper's push and grasp forces, N.
CONTACT_N, PUSH_N, GRASP_N = 0.5, 10.0, 60.0
HOME_M, RELEASE_M, OPEN_M = 0.1, 0.15, 0.08


class Item:
    """The item on the board: its size, and a spring each way."""

    def __init__(self, thickness, width, stiffness, grip_stiffness):
        self.thickness, self.width = thickness, width
        self.stiffness, self.grip_stiffness = stiffness, grip_stiffness


class Arm:
    """A kinematic arm with a parallel gripper over one item: where the hand
    and the fingers are, and the forces the item puts on them."""

    def __init__(self, item: Item):
        self.item = item
        self.z = HOME_M
        self.width = OPEN_M
        self.held = False
        # The fingertips came down open, on either side of the item.
        self.beside = False

    def push_force(self):
        """The item pushing up on the fingertips above it."""
        if self.held or self.beside:
            return 0.0
        return self.item.stiffness * max(0.0, self.item.thickness - self.z)

    def grip_force(self):
        """The item pushing the fingers apart, when they close on it."""
        reaches = self.held or self.z < self.item.thickness
        if not reaches:
            return 0.0
        return self.item.grip_stiffness * max(0.0, self.item.width - self.width)

    def step(self, step, dt):
        """Advances one step of a skill by ``dt``; whether it is done."""
        kind, target, speed = step
        if kind == "move":
            self.z = _towards(self.z, target, speed * dt)
            if self.z >= self.item.thickness:
                self.beside = False
            elif self.width > self.item.width:
                self.beside = True
            return self.z == target
        if kind == "press":
            if self.push_force() >= target:
                return True
            self.z -= speed * dt
            return False
        if kind == "fingers":
            self.width = _towards(self.width, target, speed * dt)
            if self.width > self.item.width:
                self.held = False
            return self.width == target
        if kind == "grip":
            if self.grip_force() >= target:
                self.held = True
                return True
            self.width -= speed * dt
            return False
        raise ValueError(kind)


def _blank(ros_type, store):
    """Default field values of a message of only strings, bools and ints."""
    defaults = {"string": "", "bool": False}
    return [defaults.get(desc[1][0], 0) for _, desc in store.fielddefs[ros_type][1]]


def _towards(value, target, by):
    return target if abs(target - value) <= by else value + by * (1 if target > value else -1)


def skill_steps(skill: str, item: Item):
    """A skill's steps: ``(kind, target, speed)``; ``hold`` waits ``target`` s."""
    home = ("move", HOME_M, FAST)
    if skill == "push":
        return [
            ("fingers", 0.0, FAST),
            home,
            ("move", item.thickness + 0.01, FAST),
            ("press", CONTACT_N, APPROACH),
            ("press", PUSH_N, PRESS),
            ("hold", 0.3, 0.0),
            home,
        ]
    if skill == "reset":
        return [home]
    if skill == "grasp":
        # The fingers hold a moment at the force, as a gripper's grasp
        # action settles before it reports success.
        return [
            home,
            ("fingers", OPEN_M, FAST),
            ("move", item.thickness / 2, FAST),
            ("grip", GRASP_N, CLOSE),
            ("hold", 0.1, 0.0),
        ]
    if skill == "release":
        return [("move", RELEASE_M, FAST), ("fingers", OPEN_M, FAST)]
    return None


class RobotSide:
    """The pwf_msgs interface over the simulated arm."""

    def __init__(self, args, session):
        self.args = args
        self.item = Item(args.thickness, args.width, args.stiffness, args.grip_stiffness)
        self.arm = Arm(self.item)
        self.lock = threading.Lock()
        self.answers = {}  # goal id -> (accepted, detail): asked again, answered alike
        self.goal = None  # the goal under way: dict
        self.latest = None  # the latest goal's status
        self.stopped = False
        self.halts = queue.Queue()  # (state, done Event) from the control service
        self.report = open(args.report, "a") if args.report else None
        ns = args.namespace.rstrip("/")
        kw = {"key_format": args.key_format, "domain": args.domain}
        self.node = Node(session, "pwf_robot_side", **kw)
        store = self.node.store
        self.t = store.types
        self.status_pub = self.node.publisher(f"{ns}/skill_status", "pwf_msgs/msg/SkillStatus")
        self.node.service(f"{ns}/skill", "pwf_msgs/srv/Skill", self.on_skill)
        self.node.service(f"{ns}/control", "pwf_msgs/srv/Control", self.on_control)
        broadcaster = Node(session, "franka_robot_state_broadcaster", store=store, **kw)
        gripper = Node(session, "franka_gripper", store=store, **kw)
        self.nodes = [self.node, broadcaster, gripper]
        prefix = "/franka_robot_state_broadcaster"
        self.joints = broadcaster.publisher(f"{prefix}/measured_joint_states", "sensor_msgs/msg/JointState")
        self.wrench = broadcaster.publisher(
            f"{prefix}/external_wrench_in_stiffness_frame", "geometry_msgs/msg/WrenchStamped"
        )
        self.pose = broadcaster.publisher(f"{prefix}/current_pose", "geometry_msgs/msg/PoseStamped")
        self.fingers = gripper.publisher("/franka_gripper/joint_states", "sensor_msgs/msg/JointState")
        # rosbags builds each type's codec on first use: build them now, so
        # that the first call is answered as fast as the others.
        for name in ("Skill_Request", "Skill_Response", "Control_Request", "Control_Response"):
            ros_type = f"pwf_msgs/srv/{name}"
            store.deserialize_cdr(store.serialize_cdr(self.t[ros_type](*_blank(ros_type, store)), ros_type), ros_type)

    # The services' handlers, on their own threads.

    def on_skill(self, request):
        with self.lock:
            if request.goal_id in self.answers:
                accepted, detail = self.answers[request.goal_id]
            else:
                accepted, detail = self._take(request)
                self.answers[request.goal_id] = (accepted, detail)
        return self.t["pwf_msgs/srv/Skill_Response"](accepted=accepted, detail=detail)

    def _take(self, request):
        if self.stopped:
            return False, "stopped: send RESUME first"
        if self.goal is not None:
            return False, f"goal {self.goal['id']} is still running"
        steps = skill_steps(request.skill, self.item)
        if steps is None:
            return False, f"no skill {request.skill!r}: push, reset, grasp or release"
        self.goal = {"id": request.goal_id, "skill": request.skill, "steps": steps, "held": 0.0, "states": []}
        self._status(request.goal_id, RUNNING, time.time_ns(), "")
        return True, ""

    def on_control(self, request):
        Response = self.t["pwf_msgs/srv/Control_Response"]
        if request.command == RESUME:
            with self.lock:
                self.stopped = False
            return Response(ok=True, detail="")
        if request.command not in (CANCEL, STOP):
            return Response(ok=False, detail=f"no command {request.command}")
        with self.lock:
            if request.command == STOP:
                self.stopped = True
            running = self.goal is not None and (request.command == STOP or self.goal["id"] == request.goal_id)
            if not running:
                return Response(ok=True, detail="nothing to halt")
            done = threading.Event()
            self.halts.put((STOPPED if request.command == STOP else CANCELLED, done))
        # The control loop halts the arm at its next state.
        if not done.wait(0.15):
            return Response(ok=False, detail="the arm did not come to rest")
        return Response(ok=True, detail="")

    # The control loop, at the arm's rate.

    def _status(self, goal, state, stamp_ns, detail):
        self.latest = self.t["pwf_msgs/msg/SkillStatus"](
            stamp=self._time(stamp_ns), goal_id=goal, state=state, detail=detail
        )
        self.status_pub.publish(self.latest)

    def _time(self, ns):
        return self.t["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _end(self, state, now_ns, detail=""):
        goal, self.goal = self.goal, None
        self._status(goal["id"], state, now_ns, detail)
        if self.report:
            line = {"goal": goal["id"], "skill": goal["skill"], "state": state, "states": goal["states"]}
            self.report.write(json.dumps(line) + "\n")
            self.report.flush()

    def _advance(self, dt, now_ns):
        """One tick of the goal under way."""
        goal = self.goal
        while not self.halts.empty():
            state, done = self.halts.get()
            if goal is not None:
                self._end(state, now_ns)
                goal = None
            done.set()
        if goal is None:
            return
        steps = goal["steps"]
        while steps:
            kind, target, _ = steps[0]
            if kind == "hold":
                goal["held"] += dt
                if goal["held"] < target:
                    return
                goal["held"] = 0.0
                steps.pop(0)
                continue
            if not self.arm.step(steps[0], dt):
                return
            steps.pop(0)
        self._end(SUCCEEDED, now_ns)

    def _publish(self, i, now_ns, last_fingers):
        arm, t = self.arm, self.t
        header = t["std_msgs/msg/Header"](stamp=self._time(now_ns), frame_id="fr3_link0")
        push = arm.push_force()
        if i % 10 == 0:
            last_fingers = (arm.width, arm.grip_force())
            self.fingers.publish(
                t["sensor_msgs/msg/JointState"](
                    header=header,
                    name=FINGERS,
                    position=np.array([last_fingers[0] / 2] * 2),
                    velocity=np.zeros(2),
                    effort=np.array([last_fingers[1] / 2] * 2),
                )
            )
        Vector3 = t["geometry_msgs/msg/Vector3"]
        self.wrench.publish(
            t["geometry_msgs/msg/WrenchStamped"](
                header=header,
                wrench=t["geometry_msgs/msg/Wrench"](force=Vector3(x=0.0, y=0.0, z=push), torque=Vector3(x=0.0, y=0.0, z=0.0)),
            )
        )
        z = self.args.board_z + arm.z
        self.pose.publish(
            t["geometry_msgs/msg/PoseStamped"](
                header=header,
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=z),
                    orientation=t["geometry_msgs/msg/Quaternion"](x=1.0, y=0.0, z=0.0, w=0.0),
                ),
            )
        )
        # A stand-in for the joints: shoulder and elbow follow the height.
        q = np.array([0.0, -0.4 + 2.0 * arm.z, 0.0, -2.4 + 1.5 * arm.z, 0.0, 2.0, 0.8])
        self.joints.publish(
            t["sensor_msgs/msg/JointState"](
                header=header, name=JOINTS, position=q, velocity=np.zeros(7), effort=np.full(7, 0.1 * push)
            )
        )
        if self.goal is not None:
            self.goal["states"].append([now_ns, arm.z, push, last_fingers[0], last_fingers[1]])
        return last_fingers

    def run(self, stop: threading.Event):
        dt = 1.0 / self.args.rate_hz
        start = time.perf_counter()
        last_fingers, i, last_status = (self.arm.width, 0.0), 0, time.monotonic()
        while not stop.is_set():
            now_ns = time.time_ns()
            with self.lock:
                self._advance(dt, now_ns)
                last_fingers = self._publish(i, now_ns, last_fingers)
                if self.latest is not None and time.monotonic() - last_status > 1.0:
                    self.status_pub.publish(self.latest)
                    last_status = time.monotonic()
            i += 1
            # Keep to the rate; behind, catch up at once.
            delay = start + i * dt - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def close(self):
        for node in self.nodes:
            node.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--connect", required=True, help="the Zenoh router, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--key-format", choices=["rmw_zenoh", "ros2dds"], default="rmw_zenoh")
    parser.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID")
    parser.add_argument("--namespace", default="/pwf_robot", help="where the pwf_msgs interface is")
    parser.add_argument("--rate-hz", type=float, default=1000.0, help="the arm state's rate")
    parser.add_argument("--board-z", type=float, default=0.0, help="the pose's z with the fingertips on the board, m")
    parser.add_argument("--thickness", type=float, default=0.02, help="the item's height, m")
    parser.add_argument("--width", type=float, default=0.04, help="the item's width across the grasp, m")
    parser.add_argument("--stiffness", type=float, default=2000.0, help="the item under the push, N/m")
    parser.add_argument("--grip-stiffness", type=float, default=20000.0, help="the item across the grasp, N/m")
    parser.add_argument("--report", help="append each goal's published states to this file (JSON lines)")
    args = parser.parse_args()
    if not 0 < args.width < OPEN_M or args.thickness <= 0 or args.rate_hz <= 0:
        parser.error(f"the item must be narrower than the open gripper ({OPEN_M} m), and sizes and rates positive")
    session = zenoh.open(session_config(args.connect))
    robot = RobotSide(args, session)
    stop = threading.Event()
    runner = threading.Thread(target=robot.run, args=(stop,), name="control loop")
    runner.start()
    print(f"robot side ready: {args.namespace}, {args.key_format}", flush=True)
    try:
        while runner.is_alive():
            runner.join(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        runner.join()
        robot.close()
        session.close()


if __name__ == "__main__":
    main()
