"""The Franka Panda arm and its parallel gripper, driven through inverse kinematics.

Free-space moves are kinematic (joints are set directly, a held block carried
along), which keeps an action cheap. Every move that can touch something, the
approach, the finger closure, the lift and the release, runs under physics with
position-controlled joints, so contacts are simulated.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pybullet_data

ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
HAND_LINK = 8
TCP_LINK = 11
"""``panda_grasptarget``: the point midway between the fingertips."""
FINGER_OPEN = 0.04
"""Opening of each finger when open, in metres (8 cm between the pads)."""
REST_POSE = (0.0, -0.35, 0.0, -2.2, 0.0, 1.85, 0.785)
"""A comfortable elbow-up posture used as the IK null-space target."""
HOME_TCP = (0.15, 0.0, 0.45)
"""Where the gripper waits between actions: above and behind the workspace, out of the camera's view."""


def tcp_orientation(angle: float) -> tuple[float, float, float, float]:
    """Quaternion of a gripper pointing straight down whose fingers close along ``angle``.

    ``angle`` (radians) is the world-frame direction along which the two
    fingers move; the Panda's fingers slide along the hand's local y axis.
    """
    return p.getQuaternionFromEuler([math.pi, 0.0, wrap_half_turn(angle) + math.pi / 2])


def wrap_half_turn(angle: float) -> float:
    """Map ``angle`` into ``[-pi/2, pi/2)``: a parallel gripper is symmetric under a half turn."""
    return (angle + math.pi / 2) % math.pi - math.pi / 2


class Panda:
    """A fixed-base Panda at the world origin."""

    def __init__(self, client: int) -> None:
        self.client = client
        self.body_id = p.loadURDF(
            "franka_panda/panda.urdf",
            [0.0, 0.0, 0.0],
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        info = [p.getJointInfo(self.body_id, j, physicsClientId=client) for j in ARM_JOINTS]
        self.lower = [i[8] for i in info]
        self.upper = [i[9] for i in info]
        self.ranges = [u - lo for lo, u in zip(self.lower, self.upper)]
        for link in range(-1, p.getNumJoints(self.body_id, physicsClientId=client)):
            p.changeDynamics(self.body_id, link, lateralFriction=1.0, physicsClientId=client)
        for j in FINGER_JOINTS:
            p.changeDynamics(self.body_id, j, lateralFriction=1.5, spinningFriction=0.01, physicsClientId=client)
        self.hide_from_camera()
        self.set_joints(REST_POSE, FINGER_OPEN)

    @staticmethod
    def data_path() -> str:
        return pybullet_data.getDataPath()

    def hide_from_camera(self) -> None:
        """Make the arm transparent to TinyRenderer.

        Between actions the arm waits outside the camera's view, so hiding it
        changes no pixel; it only spares the renderer the arm's large visual
        meshes (about 15 ms a frame). :mod:`lgm_lite.viz` draws it in colour.
        """
        for link in range(-1, p.getNumJoints(self.body_id, physicsClientId=self.client)):
            p.changeVisualShape(self.body_id, link, rgbaColor=[0, 0, 0, 0], physicsClientId=self.client)

    # -- joint-space helpers -------------------------------------------------
    def joints(self) -> list[float]:
        states = p.getJointStates(self.body_id, ARM_JOINTS, physicsClientId=self.client)
        return [s[0] for s in states]

    def finger_opening(self) -> float:
        """Distance between the finger pads, in metres."""
        states = p.getJointStates(self.body_id, FINGER_JOINTS, physicsClientId=self.client)
        return float(states[0][0] + states[1][0])

    def set_joints(self, arm: tuple[float, ...] | list[float], fingers: float | None = None) -> None:
        """Teleport the arm (and optionally the fingers) to a configuration, at rest."""
        for j, q in zip(ARM_JOINTS, arm):
            p.resetJointState(self.body_id, j, q, 0.0, physicsClientId=self.client)
        if fingers is not None:
            for j in FINGER_JOINTS:
                p.resetJointState(self.body_id, j, fingers, 0.0, physicsClientId=self.client)
        self.hold_position(arm, fingers)

    def hold_position(self, arm: tuple[float, ...] | list[float], fingers: float | None = None) -> None:
        """Command the position controllers to stay at ``arm`` (and ``fingers``)."""
        p.setJointMotorControlArray(
            self.body_id,
            ARM_JOINTS,
            p.POSITION_CONTROL,
            targetPositions=list(arm),
            forces=[240.0] * 7,
            positionGains=[0.3] * 7,
            physicsClientId=self.client,
        )
        if fingers is not None:
            self.command_fingers(fingers, force=40.0)

    def command_fingers(self, target: float, force: float) -> None:
        p.setJointMotorControlArray(
            self.body_id,
            FINGER_JOINTS,
            p.POSITION_CONTROL,
            targetPositions=[target, target],
            forces=[force, force],
            physicsClientId=self.client,
        )

    # -- Cartesian helpers ---------------------------------------------------
    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        state = p.getLinkState(self.body_id, TCP_LINK, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4]), np.array(state[5])

    def solve_ik(
        self,
        position: tuple[float, float, float],
        angle: float,
        seed: list[float] | None = None,
        iterations: int = 3,
    ) -> list[float]:
        """Joint angles that put the TCP at ``position``, pointing down, fingers along ``angle``.

        PyBullet's damped-least-squares IK starts from the current joints, so it
        starts from ``seed`` (the rest pose by default) and is refined a few times
        from its own answer. The arm is left where it was.
        """
        saved = self.joints()
        orientation = tcp_orientation(angle)
        seed = list(REST_POSE) if seed is None else list(seed)
        for _ in range(iterations):
            for j, q in zip(ARM_JOINTS, seed):
                p.resetJointState(self.body_id, j, q, physicsClientId=self.client)
            seed = p.calculateInverseKinematics(
                self.body_id,
                TCP_LINK,
                position,
                orientation,
                lowerLimits=self.lower,
                upperLimits=self.upper,
                jointRanges=self.ranges,
                restPoses=list(REST_POSE),
                maxNumIterations=60,
                residualThreshold=1e-5,
                physicsClientId=self.client,
            )[:7]
        for j, q in zip(ARM_JOINTS, saved):
            p.resetJointState(self.body_id, j, q, physicsClientId=self.client)
        return list(seed)
