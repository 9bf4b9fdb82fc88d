"""Vectorised forward kinematics and link-point Jacobians of a serial revolute chain.

A genetic-algorithm population needs the link points and Jacobians of many configurations per
control period; calling pinocchio once per individual costs a Python round trip each. This module
extracts the chain (fixed joint placements, joint axes, hand placement) from the pinocchio model
once and evaluates whole batches with numpy. Tests check it against pinocchio to 1e-9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

_AXIS_BY_SHORTNAME = {
    "JointModelRX": (1.0, 0.0, 0.0),
    "JointModelRY": (0.0, 1.0, 0.0),
    "JointModelRZ": (0.0, 0.0, 1.0),
}


def _rotation_about_axes(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for one unit axis and a batch of angles.

    Args:
        axes: Unit axis, shape (3,).
        angles: Angles in rad, shape (B,).

    Returns:
        Rotation matrices, shape (B, 3, 3).
    """
    x, y, z = axes
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    outer = np.outer(axes, axes)
    cosines = np.cos(angles)[:, None, None]
    sines = np.sin(angles)[:, None, None]
    return cosines * np.eye(3) + sines * skew + (1.0 - cosines) * outer


@dataclass(frozen=True)
class ChainState:
    """Kinematic state of a batch of configurations.

    Attributes:
        joint_origins_m: World position of each joint origin, shape (B, n, 3).
        joint_axes: World direction of each joint axis, shape (B, n, 3).
        hand_position_m: World position of the hand (tool centre point), shape (B, 3).
        hand_rotation: World orientation of the hand frame, shape (B, 3, 3).
    """

    joint_origins_m: np.ndarray
    joint_axes: np.ndarray
    hand_position_m: np.ndarray
    hand_rotation: np.ndarray

    @property
    def link_points_m(self) -> np.ndarray:
        """``P[0..n]``: joint origins then the hand, shape (B, n+1, 3) (docs/DESIGN.md)."""
        return np.concatenate([self.joint_origins_m, self.hand_position_m[:, None, :]], axis=1)


class SerialChainKinematics:
    """Batched kinematics of a serial chain of revolute joints.

    Attributes:
        joint_count: Number of joints n.
        placement_rotations: Fixed rotation of joint k in its parent joint frame, (n, 3, 3).
        placement_translations_m: Fixed translation of joint k in its parent frame, (n, 3).
        axes: Joint axes in their own frames, (n, 3).
        hand_rotation_in_last: Hand frame orientation in the last joint frame, (3, 3).
        hand_translation_in_last_m: Hand frame position in the last joint frame, (3,).
    """

    def __init__(self, model: pin.Model, hand_frame_id: int) -> None:
        """Extract the chain from a pinocchio model.

        Args:
            model: A pinocchio model whose joints 1..n form one serial chain of 1-DoF revolute
                joints (joint k's parent is joint k-1).
            hand_frame_id: Frame of the hand, attached to joint n.

        Raises:
            ValueError: If the model is not such a chain.
        """
        joint_count = model.njoints - 1
        rotations, translations, axes = [], [], []
        for joint_index in range(1, model.njoints):
            joint = model.joints[joint_index]
            if model.parents[joint_index] != joint_index - 1:
                raise ValueError(f"joint {model.names[joint_index]} is not in a serial chain")
            shortname = joint.shortname()
            if shortname in _AXIS_BY_SHORTNAME:
                axis = np.array(_AXIS_BY_SHORTNAME[shortname])
            elif shortname == "JointModelRevoluteUnaligned":
                axis = np.asarray(joint.extract().axis, dtype=float).copy()
            else:
                raise ValueError(f"joint {model.names[joint_index]} is {shortname}; expected a revolute joint")
            placement = model.jointPlacements[joint_index]
            rotations.append(np.array(placement.rotation))
            translations.append(np.array(placement.translation))
            axes.append(axis)
        hand_frame = model.frames[hand_frame_id]
        if hand_frame.parentJoint != joint_count:
            raise ValueError("the hand frame must be attached to the last joint")
        self.joint_count: int = joint_count
        self.placement_rotations: np.ndarray = np.array(rotations)
        self.placement_translations_m: np.ndarray = np.array(translations)
        self.axes: np.ndarray = np.array(axes)
        self.hand_rotation_in_last: np.ndarray = np.array(hand_frame.placement.rotation)
        self.hand_translation_in_last_m: np.ndarray = np.array(hand_frame.placement.translation)

    def set_hand_translation(self, translation_m: np.ndarray) -> None:
        """Move the hand frame (tool length change) in the last joint frame."""
        self.hand_translation_in_last_m = np.asarray(translation_m, dtype=float).copy()

    def compute_state(self, configurations: np.ndarray) -> ChainState:
        """Forward kinematics of a batch.

        Args:
            configurations: Joint angles in rad, shape (B, n).

        Returns:
            The chain state of every configuration.
        """
        q = np.atleast_2d(np.asarray(configurations, dtype=float))
        batch = q.shape[0]
        rotation = np.broadcast_to(np.eye(3), (batch, 3, 3))
        position = np.zeros((batch, 3))
        origins = np.empty((batch, self.joint_count, 3))
        world_axes = np.empty((batch, self.joint_count, 3))
        for k in range(self.joint_count):
            position = position + rotation @ self.placement_translations_m[k]
            rotation = rotation @ self.placement_rotations[k]
            origins[:, k] = position
            world_axes[:, k] = rotation @ self.axes[k]
            rotation = rotation @ _rotation_about_axes(self.axes[k], q[:, k])
        hand_position = position + rotation @ self.hand_translation_in_last_m
        hand_rotation = rotation @ self.hand_rotation_in_last
        return ChainState(origins, world_axes, hand_position, hand_rotation)

    def compute_link_point_jacobians(self, state: ChainState) -> np.ndarray:
        """Positional Jacobians of every link point ``P[0..n]``.

        Column j of point i is :math:`a_j \\times (P_i - o_j)` for joints j that precede the point
        (j < i in 0-based columns) and zero otherwise, since ``P[i]`` is fixed in link i's body.

        Args:
            state: Output of :meth:`compute_state`.

        Returns:
            Jacobians in world axes, shape (B, n+1, 3, n).
        """
        points = state.link_points_m  # (B, n+1, 3)
        lever = points[:, :, None, :] - state.joint_origins_m[:, None, :, :]  # (B, n+1, n, 3)
        columns = np.cross(state.joint_axes[:, None, :, :], lever)  # (B, n+1, n, 3)
        point_index = np.arange(self.joint_count + 1)[:, None]
        joint_index = np.arange(self.joint_count)[None, :]
        columns = columns * (joint_index < point_index)[None, :, :, None]
        return np.swapaxes(columns, 2, 3)

    @staticmethod
    def compute_hand_angular_jacobian(state: ChainState) -> np.ndarray:
        """Angular Jacobian of the hand in world axes, shape (B, 3, n): the joint axes."""
        return np.swapaxes(state.joint_axes, 1, 2)
