"""Shared fixtures: every physics test runs on the CPU, and on CUDA when a GPU is present."""

from __future__ import annotations

import copy

import pytest
import warp as wp

from warpfish.scene import load_scene, scene_from_dict
from warpfish.warp_init import init_warp

init_warp()

DEVICES = ["cpu"] + (["cuda:0"] if wp.get_cuda_device_count() > 0 else [])


@pytest.fixture(params=DEVICES)
def device(request) -> str:
    return request.param


@pytest.fixture(scope="session")
def paper_raw() -> dict:
    """The tables of the installed ``fukumoto2009.toml`` (plain form, every key)."""
    return load_scene("fukumoto2009.toml").to_dict()


@pytest.fixture
def make_scene(paper_raw):
    """``make_scene(water={"enabled": False}, ...)``: the paper's scene with tables overridden."""

    def make(**tables):
        data = copy.deepcopy(paper_raw)
        for table, values in tables.items():
            data.setdefault(table, {}).update(values)
        return scene_from_dict(data, "<test>")

    return make


@pytest.fixture(scope="module")
def traj():
    """3 fish of the paper's scene, 0.6 s at 50 fps (frames 0..30), phase lags 0, 0.6, 1.2
    rad; fish 1 blows up at frame 20 (plate 5 non-finite): the USD and Blender tests' input."""
    import numpy as np

    scene = load_scene("fukumoto2009.toml")
    from warpfish import build_model, simulate

    model = build_model(scene, "cpu")
    t = simulate(model, scene, 0.6, fish_count=3, waveform="sine", phase_lag=[0.0, 0.6, 1.2], fps=50.0)
    t.plate_pos = t.plate_pos.copy()
    t.plate_pos[20:, 1, 4] = np.nan
    return t
