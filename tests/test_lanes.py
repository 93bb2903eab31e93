"""The red-black joint order and the ``lanes`` kernel that runs each half-pass in parallel."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import warpfish
from warpfish import ModelBuilder, XPBDSolver
from warpfish.analysis import joint_errors
from warpfish.drive import OpenLoopDrive
from warpfish.scene import SceneError
from warpfish.solver import scene_for_kernel

LANES = {"joint_order": "red_black", "kernel": "lanes"}


def _final(model, scene, kernel: str, block_dim: int | None = None):
    """16 substeps of open-loop drive (a phase lag per fish), then 16 with the rest lengths
    held from a control (as the brain holds them); the final state and control."""
    dt = scene["solver"]["dt"]
    solver = XPBDSolver(model, 8, joint_order="red_black", kernel=kernel, block_dim=block_dim)
    lags = np.linspace(-1.0, 1.0, model.fish_count)
    drive = OpenLoopDrive(model, "sine", 3.0, 0.2, lags, dt)
    state, control = model.state(), model.control()
    solver.simulate(state, state, control, dt, 16, drive)
    driven = control.muscle_rest_length.numpy().copy()
    rng = np.random.default_rng(0)
    control.muscle_rest_length.assign((driven * rng.uniform(0.9, 1.1, driven.shape)).astype(np.float32))
    solver.simulate(state, state, control, dt, 16)
    return [state.plate_q.numpy().copy(), state.plate_v.numpy().copy(), state.plate_w.numpy().copy(), driven]


@pytest.mark.parametrize("block_dim", [None, 32])
def test_lanes_kernel_is_the_one_thread_kernel_bit_for_bit_on_the_cpu(make_scene, block_dim):
    """19 fish (a full block of 16 and a partial one), driven and then under a held control:
    the lanes kernel ends in exactly the one-thread kernel's red-black state. With block_dim 32
    Warp runs 32 cooperative lanes per block on the CPU (``enable_cpu_blocks``), so the
    barriers between the phases are exercised, not only the one-lane order."""
    scene = make_scene(drive={"waveform": "sine"})
    model = warpfish.build_model(scene, 19, "cpu")
    reference = _final(model, scene, "fish")
    saved = wp.config.enable_cpu_blocks
    wp.config.enable_cpu_blocks = block_dim is not None
    try:
        lanes = _final(model, scene, "lanes", block_dim)
    finally:
        wp.config.enable_cpu_blocks = saved
    assert np.abs(reference[0] - model.state().plate_q.numpy()).max() > 1e-4  # it moved
    for a, b in zip(reference, lanes, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.skipif(wp.get_cuda_device_count() == 0, reason="needs a GPU")
def test_lanes_kernel_matches_the_one_thread_kernel_on_cuda(make_scene):
    """On CUDA the two kernels are compiled apart (ptxas may fuse a multiply-add in one and
    not the other), so they are compared to rounding, not bit for bit, for two block sizes of
    the lanes kernel (one round per half-pass, and three). The 2e-5 (m, m/s, rad/s after 32
    substeps) was written before any GPU run; the test passed on an H100 on 2026-12-15, with
    the fish then 0.5 m apart (the largest difference was not recorded, so how tight the bound
    is remains to be seen)."""
    scene = make_scene(drive={"waveform": "sine"}, fish={"spacing": 0.2})  # 300 fish within 64 m
    model = warpfish.build_model(scene, 300, "cuda:0")
    reference = _final(model, scene, "fish")
    for block_dim in (96, 32):
        lanes = _final(model, scene, "lanes", block_dim)
        for a, b in zip(reference, lanes, strict=True):
            np.testing.assert_allclose(a, b, atol=2e-5)


def test_red_black_order_keeps_the_joints_closed_and_swims_like_the_loop_order(device, make_scene):
    """Square drive at alpha 0.25 for 2 s in red-black order (the lanes kernel): the joints
    stay closed as tightly as in the loop order's test (< 0.1 mm), and the fish swims the same
    distance as in loop order to 1 % (both orders are Gauss-Seidel on the same constraints)."""
    drive = {"amplitude": 0.25, "phase_lag": 0.8, "waveform": "square"}
    dist = {}
    for name, solver in (("loop", {}), ("red_black", LANES)):
        scene = make_scene(drive=drive, solver=solver)
        model = warpfish.build_model(scene, 1, device)
        traj = warpfish.simulate(model, scene, 2.0, fps=500.0)
        if name == "red_black":
            assert joint_errors(model, traj.plate_pos, traj.plate_quat).max() < 1e-4
        mass = model.plate_mass.numpy()
        com = np.einsum("tfpi,p->ti", traj.plate_pos, mass) / mass.sum()
        dist[name] = np.linalg.norm(com[-1] - com[0])
    assert dist["loop"] > 0.05  # it swam
    assert abs(dist["red_black"] - dist["loop"]) < 0.01 * dist["loop"]


def test_lanes_needs_the_red_black_order(make_scene):
    model = warpfish.build_model(make_scene(), 1, "cpu")
    with pytest.raises(ValueError, match="needs joint_order 'red_black'"):
        XPBDSolver(model, kernel="lanes")
    with pytest.raises(ValueError, match="joint_order must be one of"):
        XPBDSolver(model, joint_order="random")
    with pytest.raises(ValueError, match="max_blocks applies to kernel 'fish' only"):
        XPBDSolver(model, joint_order="red_black", kernel="lanes", max_blocks=4)
    with pytest.raises(SceneError, match=r"<test>: \[solver\] kernel: lanes needs joint_order"):
        make_scene(solver={"kernel": "lanes"})
    with pytest.raises(SceneError, match=r"\[solver\] joint_order: must be one of"):
        make_scene(solver={"joint_order": "even_odd"})
    scene = make_scene()
    lanes = scene_for_kernel(scene, "lanes")  # what the benchmarks' --kernel lanes runs
    assert (lanes["solver"]["kernel"], lanes["solver"]["joint_order"]) == ("lanes", "red_black")
    assert scene["solver"]["kernel"] == "fish"  # the original is left alone
    assert scene_for_kernel(scene, "fish") is scene


def test_red_black_refuses_joints_of_one_parity_that_share_a_plate():
    """Three plates in a triangle: joints 0 and 2 (both even) share plate 0, so a red-black
    half-pass could not run them at once."""
    b = ModelBuilder()
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    for i in range(3):
        b.add_plate(f"P{i}", (0.01, 0.001, 0.01), 1000.0, np.array([0.02 * i, 0.0, 0.0]), ident)
    for parent, child in ((0, 1), (1, 2), (2, 0)):
        b.add_joint("fixed", parent, child, np.array([0.01 * (parent + child), 0.0, 0.0]))
    model = b.finalize("cpu", 1)
    XPBDSolver(model)  # the loop order takes any numbering
    with pytest.raises(ValueError, match="joints 0 and 2 do"):
        XPBDSolver(model, joint_order="red_black")
