"""The shared enums (``warpfish.kernels.enums``): kernels read the values the host writes, and
the scene's names are the enums' names."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpfish.kernels import fish_model
from warpfish.kernels.drive import Drive
from warpfish.kernels.enums import Activation, JointType, Proprioception, SensorInput, Waveform
from warpfish.model import JOINT_FIXED, JOINT_HINGE
from warpfish.scene import SCHEMA

ENUMS = (JointType, Waveform, Activation, Proprioception, SensorInput)


@wp.kernel
def _read_enums_in_kernel(out: wp.array(dtype=int)):
    # every member, spelled as the kernels spell them
    out[0] = JointType.FIXED
    out[1] = JointType.HINGE
    out[2] = Waveform.NONE
    out[3] = Waveform.SQUARE
    out[4] = Waveform.SINE
    out[5] = Activation.TANH
    out[6] = Activation.RELU
    out[7] = Proprioception.NONE
    out[8] = Proprioception.HINGES
    out[9] = Proprioception.MUSCLES
    out[10] = SensorInput.INTENSITY
    out[11] = SensorInput.BEARING
    out[12] = SensorInput.ELEVATION
    out[13] = SensorInput.DISTANCE
    out[14] = SensorInput.FORWARD
    out[15] = SensorInput.LEFT
    out[16] = SensorInput.UP
    # the module-level names that kernels import from fish_model
    out[17] = fish_model.JOINT_FIXED
    out[18] = fish_model.JOINT_HINGE


@wp.kernel
def _compare_struct_field(drive: Drive, out: wp.array(dtype=int)):
    # a struct field set on the host, compared in the kernel as the substep kernels compare it
    out[0] = wp.where(drive.waveform == Waveform.NONE, 1, 0)
    out[1] = wp.where(drive.waveform == Waveform.SQUARE, 1, 0)
    out[2] = wp.where(drive.waveform == Waveform.SINE, 1, 0)


def test_kernels_read_the_host_values(device):
    host = [int(m) for E in ENUMS for m in E]
    assert len(host) == 17, "a member was added: spell it in _read_enums_in_kernel too"
    host += [int(JointType.FIXED), int(JointType.HINGE)]
    out = wp.full(len(host), -99, dtype=int, device=device)
    wp.launch(_read_enums_in_kernel, dim=1, inputs=[out], device=device)
    np.testing.assert_array_equal(out.numpy(), host)
    assert (JOINT_FIXED, JOINT_HINGE) == (JointType.FIXED, JointType.HINGE)  # warpfish.model's names

    out = wp.zeros(3, dtype=int, device=device)
    drive = Drive()  # default-constructed: the drive is off
    wp.launch(_compare_struct_field, dim=1, inputs=[drive, out], device=device)
    np.testing.assert_array_equal(out.numpy(), [1, 0, 0])
    for i, w in enumerate((Waveform.SQUARE, Waveform.SINE), start=1):
        drive.waveform = int(w)
        wp.launch(_compare_struct_field, dim=1, inputs=[drive, out], device=device)
        np.testing.assert_array_equal(out.numpy(), np.eye(3, dtype=int)[i])


def test_scene_names_are_the_enum_names():
    assert set(SCHEMA["drive"]["waveform"].choices) == set(Waveform.labels()) - {"none"}
    assert set(SCHEMA["brain"]["activation"].choices) == set(Activation.labels())
    assert set(SCHEMA["brain"]["proprioception"].choices) == set(Proprioception.labels())
    assert SCHEMA["sensor"]["inputs"].choices == SensorInput.labels()
    assert Waveform.parse("sine") is Waveform.SINE and Waveform.SINE.label == "sine"
    for bad in ("Sine", "SINE", "triangle", ""):
        with pytest.raises(ValueError, match="Waveform must be one of"):
            Waveform.parse(bad)
