"""franka-sim with the external wrench a real Franka estimates.

franka-sim (1.1.7) serves the Franka's network protocol from MuJoCo but
leaves O_F_ext_hat_K, K_F_ext_hat_K and tau_ext_hat_filtered at zero. This
launcher fills them in after every state franka-sim builds: the sum of
MuJoCo's contact forces between the robot's bodies and the rest of the
scene, as a wrench about the end effector in the base frame, with the
joint torques J^T w that it takes. It is a test fixture: a real robot
estimates the wrench from its joint torques, with an offset and noise
this does not model. It also lets the food fall under gravity (franka-sim
compensates it on every body), so that the release drops it.

Sign: the force the robot exerts on what it touches (pressing down on the
food reads negative z), which `pwf agent franka --wrench-sign exerted`
expects; PWF_FRANKA_SIM_WRENCH=on-robot flips it.

    FR3_MJCF=scene.xml FRANKA_HAND_MJCF=hand.xml python launch.py [franka-sim options]
"""

import os
import signal
import sys

import mujoco
import numpy as np

import franka_sim.mujoco_franka_sim as franka_mujoco
from franka_sim.run_server import main as run_server

# The estimate is this times the wrench acting on the robot.
SIGN = {"exerted": -1.0, "on-robot": 1.0}[os.environ.get("PWF_FRANKA_SIM_WRENCH", "exerted")]


def subtree(model, root):
    """Which bodies lie in the subtree of body `root`."""
    inside = np.zeros(model.nbody, dtype=bool)
    for body in range(model.nbody):
        inside[body] = body == root or (body > 0 and inside[model.body_parentid[body]])
    return inside


original_build = franka_mujoco.build_model


def build_with_weighty_food(*args, **kwargs):
    """franka-sim compensates gravity on every body; the food's must fall
    when the gripper lets it go."""
    model, prefix = original_build(*args, **kwargs)
    for body in range(model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or ""
        if name.startswith("food"):
            model.body_gravcomp[body] = 0.0
    return model, prefix


original_publish = franka_mujoco.MujocoFrankaSim._read_and_publish_state


def publish_with_wrench(self):
    original_publish(self)
    model, data = self.model, self.data
    if getattr(self, "_pwf_robot", None) is None:
        base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{self.prefix}link0")
        hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{self.prefix}link7")
        self._pwf_robot = subtree(model, base)
        self._pwf_distal = self._pwf_robot & subtree(model, hand)
        self._pwf_jacobian = np.zeros((3, model.nv))
        self._pwf_contact = np.zeros(6)
    robot, distal = self._pwf_robot, self._pwf_distal
    snapshot = self._state_snapshot
    pose = np.asarray(snapshot["O_T_EE"], dtype=float).reshape(4, 4).T  # column-major on the wire
    ee, rotation = pose[:3, 3], pose[:3, :3]
    on_hand, on_arm, arm_torque = np.zeros(6), np.zeros(6), np.zeros(7)
    n = data.ncon
    if n:
        contacts = data.contact
        body1 = model.geom_bodyid[contacts.geom1[:n]]
        body2 = model.geom_bodyid[contacts.geom2[:n]]
        robot1, robot2 = robot[body1], robot[body2]
        live = (contacts.efc_address[:n] >= 0) & (contacts.exclude[:n] == 0) & (robot1 != robot2)
        for i in np.flatnonzero(live):
            mujoco.mj_contactForce(model, data, int(i), self._pwf_contact)
            # In the contact frame, acting on geom2 along +normal.
            force = contacts.frame[i].reshape(3, 3).T @ self._pwf_contact[:3]
            body = body2[i] if robot2[i] else body1[i]
            if not robot2[i]:
                force = -force
            at = contacts.pos[i]
            wrench = on_hand if distal[body] else on_arm
            wrench[:3] += force
            wrench[3:] += np.cross(at - ee, force)
            if not distal[body]:
                mujoco.mj_jac(model, data, self._pwf_jacobian, None, at, body)
                arm_torque += self._pwf_jacobian[:, self.arm_dofs_idx].T @ force
    on_robot = on_hand + on_arm
    torque = snapshot["O_J_EE"].T @ on_hand + arm_torque
    estimate = SIGN * on_robot
    snapshot = dict(snapshot)  # a published snapshot is never changed
    snapshot["O_F_ext_hat_K"] = estimate
    snapshot["K_F_ext_hat_K"] = np.concatenate([rotation.T @ estimate[:3], rotation.T @ estimate[3:]])
    snapshot["tau_ext_hat_filtered"] = SIGN * torque
    self._state_snapshot = snapshot


franka_mujoco.build_model = build_with_weighty_food
franka_mujoco.MujocoFrankaSim._read_and_publish_state = publish_with_wrench

def interrupt(signum, frame):
    raise KeyboardInterrupt


if __name__ == "__main__":
    # franka-sim shuts down cleanly on KeyboardInterrupt. Started in the
    # background without job control, Python inherits SIGINT ignored:
    # both SIGINT and SIGTERM are made to raise it.
    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
    sys.argv[0] = "franka_sim.run_server"
    run_server()
