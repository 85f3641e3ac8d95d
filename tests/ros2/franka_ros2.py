"""A stand-in for franka_ros2 and its sensors, publishing over Zenoh as
rmw_zenoh (or zenoh-bridge-ros2dds) would, for pwf's interop tests.

    franka_ros2.py ENDPOINT KEY_FORMAT STATES

At 1 kHz it publishes franka_robot_state_broadcaster's standard topics
(measured joint states, external wrench, current pose), and the gripper's
joint states every 10 ms; a compressed camera image at 30 Hz; audio
(stamped chunks of 10 ms, and their AudioInfo). The values are functions
of the state's index ``i``, which pwf's test recomputes:

    stamp     = T0 + i ms
    position  = 0.1 (j + 1) + 1e-5 i      joint j = 0..6
    velocity  = 0.01 j - 1e-6 i
    effort    = j + 0.001 i
    force     = (0.1, -0.2, 5 + 0.001 i), torque (0.01, 0.02, 0.03)
    pose      = (0.5, 0.0, 0.6 + 1e-5 i), orientation (1, 0, 0, 0)
    fingers   = 0.02 m and 30 N each

Joint state ``STATES // 2`` is never sent: its sequence number is used up,
as a message lost on the way is. One malformed payload (a truncated joint
state) goes on the joint states' key after the last state. The wrench and
the pose of index i go out before its joint state, which drives pwf's arm
state. It prints one JSON line of what it sent.
"""

import io
import json
import sys
import time

import numpy as np
import zenoh
from PIL import Image as PilImage

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "deploy/ros2"))
from ros2_zenoh import Node, session_config  # noqa: E402

T0 = 1_800_000_000_000_000_000
JOINTS = [f"fr3_joint{j}" for j in range(1, 8)]


def main():
    endpoint, key_format, states = sys.argv[1], sys.argv[2], int(sys.argv[3])
    session = zenoh.open(session_config(endpoint))
    broadcaster = Node(session, "franka_robot_state_broadcaster", key_format=key_format)
    store = broadcaster.store
    t = store.types
    Header, Time = t["std_msgs/msg/Header"], t["builtin_interfaces/msg/Time"]

    def header(ns, frame="base"):
        return Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame)

    prefix = "/franka_robot_state_broadcaster"
    joints = broadcaster.publisher(f"{prefix}/measured_joint_states", "sensor_msgs/msg/JointState")
    wrench = broadcaster.publisher(
        f"{prefix}/external_wrench_in_stiffness_frame", "geometry_msgs/msg/WrenchStamped"
    )
    pose = broadcaster.publisher(f"{prefix}/current_pose", "geometry_msgs/msg/PoseStamped")
    gripper_node = Node(session, "franka_gripper", key_format=key_format, store=store)
    gripper = gripper_node.publisher("/franka_gripper/joint_states", "sensor_msgs/msg/JointState")
    camera_node = Node(session, "camera", key_format=key_format, store=store)
    camera = camera_node.publisher(
        "/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage", reliable=False, depth=5
    )
    audio_node = Node(session, "audio_capture", key_format=key_format, store=store)
    audio = audio_node.publisher("/audio/audio_stamped", "audio_common_msgs/msg/AudioDataStamped")
    audio_info = audio_node.publisher("/audio/audio_info", "audio_common_msgs/msg/AudioInfo")
    # Declarations reach the router, and pwf's subscriptions reach us.
    time.sleep(1.0)

    jpeg = io.BytesIO()
    PilImage.new("RGB", (320, 240), (200, 120, 40)).save(jpeg, format="JPEG")
    jpeg = jpeg.getvalue()
    audio_info.publish(
        t["audio_common_msgs/msg/AudioInfo"](
            channels=1, sample_rate=48_000, sample_format="S16LE", bitrate=768_000, coding_format="wave"
        )
    )
    ramp = (np.arange(480, dtype=np.int16) * 7).tobytes()

    Vector3, Wrench = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Wrench"]
    Point, Quaternion, Pose = (
        t["geometry_msgs/msg/Point"],
        t["geometry_msgs/msg/Quaternion"],
        t["geometry_msgs/msg/Pose"],
    )
    skipped = states // 2
    sent = {"states": 0, "images": 0, "audio": 0, "skipped": skipped}
    start = time.perf_counter()
    for i in range(states):
        stamp = T0 + i * 1_000_000
        if i % 10 == 0:
            gripper.publish(
                t["sensor_msgs/msg/JointState"](
                    header=header(stamp),
                    name=["fr3_finger_joint1", "fr3_finger_joint2"],
                    position=np.array([0.02, 0.02]),
                    velocity=np.array([0.0, 0.0]),
                    effort=np.array([30.0, 30.0]),
                )
            )
            audio.publish(
                t["audio_common_msgs/msg/AudioDataStamped"](
                    header=header(stamp, "mic"),
                    audio=t["audio_common_msgs/msg/AudioData"](data=np.frombuffer(ramp, dtype=np.uint8)),
                )
            )
            sent["audio"] += 1
        if i % 33 == 0:
            camera.publish(
                t["sensor_msgs/msg/CompressedImage"](
                    header=header(stamp, "camera_color_optical_frame"),
                    format="jpeg",
                    data=np.frombuffer(jpeg, dtype=np.uint8),
                )
            )
            sent["images"] += 1
        wrench.publish(
            t["geometry_msgs/msg/WrenchStamped"](
                header=header(stamp, "fr3_hand_tcp"),
                wrench=Wrench(
                    force=Vector3(x=0.1, y=-0.2, z=5 + 0.001 * i),
                    torque=Vector3(x=0.01, y=0.02, z=0.03),
                ),
            )
        )
        pose.publish(
            t["geometry_msgs/msg/PoseStamped"](
                header=header(stamp),
                pose=Pose(
                    position=Point(x=0.5, y=0.0, z=0.6 + 1e-5 * i),
                    orientation=Quaternion(x=1.0, y=0.0, z=0.0, w=0.0),
                ),
            )
        )
        if i == skipped:
            joints.skip()
        else:
            js = [float(j) for j in range(7)]
            joints.publish(
                t["sensor_msgs/msg/JointState"](
                    header=header(stamp),
                    name=JOINTS,
                    position=np.array([0.1 * (j + 1) + 1e-5 * i for j in js]),
                    velocity=np.array([0.01 * j - 1e-6 * i for j in js]),
                    effort=np.array([j + 0.001 * i for j in js]),
                ),
                # Every other state big-endian: CDR allows both.
                little_endian=i % 2 == 0,
            )
            sent["states"] += 1
        # Keep to 1 kHz; behind, catch up at once.
        delay = start + (i + 1) / 1000 - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    joints.put_bytes(b"\x00\x01\x00\x00\x05\x00")
    sent["malformed"] = 1
    # The last puts reach pwf before the session closes.
    time.sleep(1.0)
    for node in (broadcaster, gripper_node, camera_node, audio_node):
        node.close()
    session.close()
    print(json.dumps(sent))


if __name__ == "__main__":
    main()
