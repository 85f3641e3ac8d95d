"""rosbags' side of pwf's CDR agreement test.

Reads, on stdin, pwf's CDR of the fixtures below as JSON
``{type: {"le": hex, "be": hex}}``, and prints, per type, rosbags' own
CDR of the same fixture in both byte orders, its RIHS01 hash and ros2msg
definition, and whether rosbags reads pwf's bytes back as the fixture; and
the RIHS01 hashes of the services.
The fixtures are the same values as tests/ros2.rs builds.
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "deploy/ros2"))
from ros2_zenoh import _register_service, typestore  # noqa: E402

store = typestore()
T = store.types


def header(frame):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=-3, nanosec=999_999_999), frame_id=frame)


def f64(values):
    return np.array(values, dtype=np.float64)


def u8(values):
    return np.frombuffer(bytes(values), dtype=np.uint8)


V3, W, P, Q, Pose = (T[f"geometry_msgs/msg/{n}"] for n in ("Vector3", "Wrench", "Point", "Quaternion", "Pose"))
FIXTURES = {
    "builtin_interfaces/msg/Time": T["builtin_interfaces/msg/Time"](sec=1_800_000_000, nanosec=5),
    "std_msgs/msg/Header": header("a"),
    "std_msgs/msg/String": T["std_msgs/msg/String"](data="squeeze_start {\"food\": \"kiwi\"}"),
    "sensor_msgs/msg/JointState": T["sensor_msgs/msg/JointState"](
        header=header("base"),
        name=["fr3_joint1", "j", ""],
        position=f64([0.1, -2.5, 3e-300]),
        velocity=f64([]),
        effort=f64([1.0, 2.0, 3.0]),
    ),
    "geometry_msgs/msg/WrenchStamped": T["geometry_msgs/msg/WrenchStamped"](
        header=header("fr3_hand_tcp"), wrench=W(force=V3(x=1.0, y=-2.0, z=10.5), torque=V3(x=0.0, y=0.25, z=-0.125))
    ),
    "geometry_msgs/msg/PoseStamped": T["geometry_msgs/msg/PoseStamped"](
        header=header("fr3_link0"), pose=Pose(position=P(x=0.5, y=0.0, z=0.6), orientation=Q(x=1.0, y=0.0, z=0.0, w=0.0))
    ),
    "sensor_msgs/msg/Image": T["sensor_msgs/msg/Image"](
        header=header("cam"), height=2, width=3, encoding="rgb8", is_bigendian=1, step=9, data=u8(range(18))
    ),
    "sensor_msgs/msg/CompressedImage": T["sensor_msgs/msg/CompressedImage"](
        header=header("cam"), format="jpeg", data=u8([0xFF, 0xD8, 0xFF, 0xD9, 7])
    ),
    "audio_common_msgs/msg/AudioData": T["audio_common_msgs/msg/AudioData"](data=u8([1, 2, 3])),
    "audio_common_msgs/msg/AudioDataStamped": T["audio_common_msgs/msg/AudioDataStamped"](
        header=header("mic"), audio=T["audio_common_msgs/msg/AudioData"](data=u8([9] * 7))
    ),
    "audio_common_msgs/msg/AudioInfo": T["audio_common_msgs/msg/AudioInfo"](
        channels=2, sample_rate=48_000, sample_format="S16LE", bitrate=1_536_000, coding_format="wave"
    ),
    "pwf_msgs/srv/Skill_Request": T["pwf_msgs/srv/Skill_Request"](
        goal_id="conductor-1a2b-7", skill="push", trial="banana/s05/t1"
    ),
    "pwf_msgs/srv/Skill_Response": T["pwf_msgs/srv/Skill_Response"](accepted=False, detail="goal g6 is still running"),
    "pwf_msgs/srv/Control_Request": T["pwf_msgs/srv/Control_Request"](command=2, goal_id=""),
    "pwf_msgs/srv/Control_Response": T["pwf_msgs/srv/Control_Response"](ok=True, detail="x"),
    "pwf_msgs/msg/SkillStatus": T["pwf_msgs/msg/SkillStatus"](
        stamp=T["builtin_interfaces/msg/Time"](sec=1_800_000_000, nanosec=7), goal_id="g", state=4, detail="reflex"
    ),
}

#: Service types whose RIHS01 hash is checked: pwf's, and rmw_zenoh's
#: documented example, which checks the way service hashes are computed.
SERVICES = {
    "pwf_msgs/srv/Skill": None,
    "pwf_msgs/srv/Control": None,
    "example_interfaces/srv/AddTwoInts": "int64 a\nint64 b\n---\nint64 sum\n",
}


def cdr(message, name, little_endian):
    return bytes(store.serialize_cdr(message, name, little_endian=little_endian)).hex()


def main():
    from_pwf = json.load(sys.stdin)
    out = {}
    for name, message in FIXTURES.items():
        ours = cdr(message, name, True)

        def reads_back(hex_bytes):
            try:
                back = store.deserialize_cdr(bytes.fromhex(hex_bytes), name)
            except Exception as e:  # noqa: BLE001 - reported to the Rust side
                return f"error: {e}"
            return cdr(back, name, True) == ours

        out[name] = {
            "le": ours,
            "be": cdr(message, name, False),
            "hash": store.hash_rihs01(name),
            "definition": store.generate_msgdef(name, ros_version=2)[0],
            "reads_pwf_le": reads_back(from_pwf[name]["le"]),
            "reads_pwf_be": reads_back(from_pwf[name]["be"]),
        }
    services = {}
    for name, text in SERVICES.items():
        if text is not None:
            _register_service(store, name, text)
        services[name] = store.hash_rihs01(name)
    print(json.dumps({"messages": out, "services": services}))


if __name__ == "__main__":
    main()
