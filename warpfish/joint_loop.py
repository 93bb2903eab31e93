"""The fish's joints as one closed loop with parallel hinge axes: the layout the direct joint
solve (:mod:`warpfish.kernels.joints`) needs, found and checked once on the host.

The paper's fish is a ring of plates (left side, nose, right side, tail) joined by hinges
about the vertical and by two fixed joints. The solver walks the ring in order: loop position
``k`` holds plate ``loop_plate[k]``, and loop joint ``k`` joins it to ``loop_plate[k + 1]``
(``loop_plate[0]`` after the last). Each loop joint is stored oriented along the walk
(``a`` = plate ``k``, ``b`` = plate ``k + 1``), whatever its parent and child were.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warpfish.kernels.enums import JointType

from .geometry import quat_conj, quat_rotate

__all__ = ["JointLoop", "joint_loop"]

AXIS_TOLERANCE = 1.0e-6
"""Largest ``1 - cos`` between two joints' axes (fish frame) for them to count as parallel."""


@dataclass(frozen=True)
class JointLoop:
    """The joints walked round the loop (J = P) or along the chain (J = P - 1).

    ``plate`` [P] (int): plate at each loop position; ``joint`` [J] (int): the model's joint
    index of loop joint ``k``, which joins positions ``k`` and ``k + 1`` (mod P); ``joint_type``
    [J] (int, as the model's); ``anchor_a`` / ``anchor_b`` [J, 3] (m): the joint's anchor in the
    frame of plate ``k`` / plate ``k + 1``; ``rel_rest`` [J, 4] (x, y, z, w): ``q_a^-1 q_b`` at
    rest; ``plate_axis`` [P, 3]: the hinge axis in each plate's frame (unit; the same world axis
    for every plate at rest); ``reference`` [3]: a unit vector in the frame of plate
    ``plate[0]``, the one of its frame's axes least aligned with the hinge axis, from which the
    solve takes its in-plane basis."""

    plate: np.ndarray
    joint: np.ndarray
    joint_type: np.ndarray
    anchor_a: np.ndarray
    anchor_b: np.ndarray
    rel_rest: np.ndarray
    plate_axis: np.ndarray
    reference: np.ndarray


def joint_loop(
    joint_parent: np.ndarray,
    joint_child: np.ndarray,
    joint_type: np.ndarray,
    anchor_parent: np.ndarray,
    anchor_child: np.ndarray,
    rel_rest: np.ndarray,
    axis_parent: np.ndarray,
    plate_rest_quat: np.ndarray,
) -> JointLoop:
    """Walk the joints (arrays [J] as in :class:`warpfish.Model`) round their loop, starting at
    plate 0 along its lowest-numbered joint, or along their chain from its lower-numbered end;
    ``plate_rest_quat`` [P, 4] the plates' rest orientations in the fish frame. With no joints
    the plates are just listed.

    Raises ``ValueError`` unless the joints form one loop (J = P) or one chain (J = P - 1)
    through every plate and all joint axes are parallel (what the direct solve's split into
    in-plane and out-of-plane motion assumes)."""
    par = np.asarray(joint_parent, dtype=np.int64)
    chi = np.asarray(joint_child, dtype=np.int64)
    n_plates, n_joints = len(plate_rest_quat), len(par)
    if n_joints == 0:
        z = np.zeros((0, 3))
        return JointLoop(
            plate=np.arange(n_plates, dtype=np.int32),
            joint=np.zeros(0, np.int32),
            joint_type=np.zeros(0, np.int32),
            anchor_a=z,
            anchor_b=z,
            rel_rest=np.zeros((0, 4)),
            plate_axis=np.tile([0.0, 0.0, 1.0], (n_plates, 1)),
            reference=np.array([1.0, 0.0, 0.0]),
        )
    joints_of: list[list[int]] = [[] for _ in range(n_plates)]
    for j in range(n_joints):
        joints_of[par[j]].append(j)
        joints_of[chi[j]].append(j)
    degree = np.array([len(js) for js in joints_of])
    ends = np.flatnonzero(degree == 1)
    is_loop = n_joints == n_plates and np.all(degree == 2)
    is_chain = n_joints == n_plates - 1 and len(ends) == 2 and np.all(degree[degree != 1] == 2)
    if not (is_loop or is_chain):
        raise ValueError(
            f"the direct joint solve needs the joints to form one loop or one chain through every plate; "
            f"these {n_joints} joints join {n_plates} plates otherwise"
        )
    start = 0 if is_loop else int(ends[0])
    plates, joints = [start], []
    j = min(joints_of[start])
    while True:
        joints.append(j)
        here = plates[-1]
        nxt = int(chi[j] if par[j] == here else par[j])
        if nxt == start or len(joints) == n_joints:
            if nxt != start:
                plates.append(nxt)
            break
        plates.append(nxt)
        if degree[nxt] != 2:  # the walk ended at a chain's end with joints left elsewhere
            break
        j = joints_of[nxt][0] if joints_of[nxt][1] == j else joints_of[nxt][1]
    if len(set(plates)) != n_plates:
        raise ValueError(
            f"the joints do not form one loop or chain: the walk passes {len(set(plates))} of {n_plates} plates"
        )
    plate = np.asarray(plates)
    joint = np.asarray(joints)
    forward = par[joint] == plate[: len(joint)]  # parent is plate k: the joint already points along the walk
    anchor_a = np.where(forward[:, None], anchor_parent[joint], anchor_child[joint])
    anchor_b = np.where(forward[:, None], anchor_child[joint], anchor_parent[joint])
    rel = np.where(forward[:, None], rel_rest[joint], quat_conj(rel_rest[joint]))
    # the hinges' axes (a fixed joint's stored axis means nothing: its rows are complete in any basis)
    hinges = np.flatnonzero(np.asarray(joint_type) == int(JointType.HINGE))
    axis = np.array([0.0, 0.0, 1.0])
    if len(hinges):
        world_axis = quat_rotate(plate_rest_quat[par[hinges]], axis_parent[hinges])  # fish frame
        world_axis /= np.linalg.norm(world_axis, axis=1, keepdims=True)
        cos = world_axis @ world_axis[0]
        if np.any(np.abs(cos) < 1.0 - AXIS_TOLERANCE):
            worst = int(np.argmin(np.abs(cos)))
            raise ValueError(
                f"the direct joint solve needs parallel hinge axes; joint {hinges[worst]}'s axis is "
                f"{np.degrees(np.arccos(np.clip(abs(cos[worst]), -1, 1))):.3g} degrees off joint {hinges[0]}'s"
            )
        axis = world_axis[0]
    plate_axis = quat_rotate(quat_conj(plate_rest_quat), np.broadcast_to(axis, (n_plates, 3)))
    reference = np.eye(3)[int(np.argmin(np.abs(plate_axis[plate[0]])))]  # the first on a tie: x
    return JointLoop(
        plate=plate.astype(np.int32),
        joint=joint.astype(np.int32),
        joint_type=np.asarray(joint_type)[joint].astype(np.int32),
        anchor_a=anchor_a,
        anchor_b=anchor_b,
        rel_rest=rel,
        plate_axis=plate_axis,
        reference=reference,
    )
