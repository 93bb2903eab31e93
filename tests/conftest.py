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
    """The raw tables of the installed ``fukumoto2009.toml``."""
    return load_scene("fukumoto2009.toml").raw


@pytest.fixture
def make_scene(paper_raw):
    """``make_scene(water={"enabled": False}, ...)``: the paper's scene with tables overridden."""

    def make(**tables):
        data = copy.deepcopy(paper_raw)
        for table, values in tables.items():
            data.setdefault(table, {}).update(values)
        return scene_from_dict(data, "<test>")

    return make
