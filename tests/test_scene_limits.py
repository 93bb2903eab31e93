"""The scene check's limits: the solver's capacity, iteration and quadrature caps, sampling
rates, seeds and populations, float32's range, exact positions and clocks, the lights and
mirrored trials; a flag goes through the same check as its key."""

from __future__ import annotations

import numpy as np
import pytest

import warpfish
from warpfish.scene import MAX_ITERATIONS, MAX_QUADRATURE, SceneError, load_scene

PAPER_WIDTHS = [0.060, 0.090, 0.050, 0.030, 0.020, 0.050]


@pytest.mark.parametrize(
    "tables, ok, field, words",
    [
        ({"body": {"plate_widths": PAPER_WIDTHS + [0.02, 0.02]}}, True, "", ""),
        ({"body": {"plate_widths": PAPER_WIDTHS + [0.02, 0.02, 0.02]}}, False, "[body] plate_widths", "at most 8"),
        ({"solver": {"iterations": MAX_ITERATIONS}}, True, "", ""),
        ({"solver": {"iterations": MAX_ITERATIONS + 1}}, False, "[solver] iterations", "<= 16"),
        ({"solver": {"iterations": 1_000_000_000}}, False, "[solver] iterations", "no longer close"),
        ({"water": {"quadrature": [MAX_QUADRATURE, 1]}}, True, "", ""),
        ({"water": {"quadrature": [MAX_QUADRATURE + 1, 2]}}, False, "[water] quadrature", "1..16"),
        ({"drive": {"frequency": 999.0}}, True, "", ""),
        ({"drive": {"frequency": 1000.0}}, False, "[drive] frequency", "Nyquist"),
        ({"brain": {"control_rate": 2000.0, "clock_frequency": [0.5, 999.0]}}, True, "", ""),
        ({"brain": {"control_rate": 2001.0}}, False, "[brain] control_rate", "faster than the substeps"),
        ({"brain": {"clock_frequency": [0.5, 25.0]}}, False, "[brain] clock_frequency", "Nyquist"),
        ({"evolution": {"seed": 2**63 - 1}}, True, "", ""),
        ({"evolution": {"seed": -1}}, False, "[evolution] seed", "0..2^63-1"),
        ({"evolution": {"population": 2}}, True, "", ""),
        ({"evolution": {"population": 1}}, False, "[evolution] population", ">= 2"),
        ({"drive": {"amplitude": 5.0}}, False, "[drive] amplitude", "must be in [0, 1), got 5.0"),
        # numbers the float32 kernels cannot hold, or that make masses they cannot divide by
        ({"body": {"plate_density": 1e308}}, False, "[body] plate_density", "beyond float32's range"),
        ({"water": {"density": 1e308}}, False, "[water] density", "beyond float32's range"),
        ({"joints": {"hinge_damping": 1e-40}}, False, "[joints] hinge_damping", "beyond float32's range"),
        ({"body": {"plate_density": 1e-30}}, False, "[body] plate_density", "divide by masses and moments in float32"),
        ({"body": {"plate_density": 1e30}}, True, "", ""),
        # positions beyond those the float64 frame keeps exact
        ({"fish": {"position": [9.0e6, 0.0, -1.0]}}, True, "", ""),
        ({"fish": {"position": [1.0e12, 0.0, -1.0]}}, False, "[fish] position", "beyond 1e+07 m"),
        ({"light": {"distance": [0.4, 1.0e12]}}, False, "[light] distance", "beyond 1e+07 m"),
        # the lights: a range that runs backwards, a light at the eye
        ({"light": {"distance": [0.7, 0.4]}}, False, "[light] distance", "needs low <= high, got [0.7, 0.4]"),
        ({"light": {"distance": [1e-9, 1e-9]}}, False, "[light] distance", "at least 1 mm from the eye"),
        ({"light": {"positions": [[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]]}}, False, "[light] positions", "entry 1"),
        # mirrored trials come in pairs (one trial is not mirrored)
        ({"evolution": {"trials": 3}}, False, "[evolution] trials", "[light] mirror = true"),
        ({"evolution": {"trials": 1}}, True, "", ""),
        ({"evolution": {"trials": 3}, "light": {"mirror": False}}, True, "", ""),
        ({"gpu": {"trials": 5}}, False, "[gpu] trials", "use an even number of trials"),
        # the device clocks count exactly to 2^24 steps; an episode holds at least one control step
        ({"evolution": {"episode_seconds": 1e9}}, False, "[evolution] episode_seconds", "float32 clock"),
        ({"evolution": {"episode_seconds": 3.0e5}}, True, "", ""),
        ({"evolution": {"episode_seconds": 0.001}}, False, "[evolution] episode_seconds", "one control period"),
        ({"solver": {"dt": 1e-20}}, False, "[solver] dt", "substeps per control period"),
        # a turning light's arcs last a control period at least; the eye's inputs are named, once each
        ({"light": {"speed": 0.08, "turn_rate": 0.5, "turn_interval": 0.02}}, True, "", ""),
        (
            {"light": {"speed": 0.08, "turn_rate": 0.5, "turn_interval": 1e-6}},
            False,
            "[light] turn_interval",
            "shorter than one control period",
        ),  # fmt: skip
        ({"sensor": {"inputs": ["left", "nose"]}}, False, "[sensor] inputs", "each must be one of"),
        ({"sensor": {"inputs": ["left", "left"]}}, False, "[sensor] inputs", "lists an entry twice"),
        ({"sensor": {"inputs": []}}, False, "[sensor] inputs", "needs at least one entry"),
        ({"brain": {"modulation": True, "clock": False}}, False, "[brain] modulation", "needs clock = true"),
        # genes drawn beyond float32 weights (CMA-ES asserts on means beyond 1e32)
        ({"evolution": {"init_scale": 3e38}}, False, "[evolution] init_scale", "at most 1e+30"),
        ({"evolution": {"sigma": 1e31}}, False, "[evolution] sigma", "at most 1e+30"),
        ({"evolution": {"mutation_scale": 1e30}}, True, "", ""),
    ],
)
def test_limits(make_scene, tables, ok, field, words):
    if ok:
        make_scene(**tables)
        return
    with pytest.raises(SceneError) as info:
        make_scene(**tables)
    assert f"<test>: {field}: " in str(info.value) and words in str(info.value), info.value


def test_a_flag_is_checked_as_its_key_and_named(make_scene):
    scene = make_scene()
    with pytest.raises(SceneError) as from_file:
        make_scene(drive={"amplitude": 5.0})
    with pytest.raises(SceneError) as from_flag:
        scene.override("--amplitude", "drive", "amplitude", 5.0)
    assert str(from_flag.value) == "--amplitude 5.0: [drive] amplitude: must be in [0, 1), got 5.0"
    assert str(from_file.value).split(": ", 1)[1] == str(from_flag.value).split(": ", 1)[1]  # the same check
    fast = scene.override("--frequency", "drive", "frequency", 3.0)
    assert fast.drive.frequency == 3.0 and fast.path == "<test> (--frequency 3.0)"
    assert scene.drive.frequency == 2.0  # a copy


def test_the_api_drive_arrays_follow_the_same_rules(make_scene):
    scene = make_scene()
    model = warpfish.build_model(scene, "cpu")
    with pytest.raises(ValueError, match=r"amplitude must be in \[0, 1\)"):
        warpfish.simulate(model, scene, 0.01, fish_count=2, amplitude=np.array([0.1, 1.5]))
    with pytest.raises(ValueError, match="Nyquist"):
        warpfish.simulate(model, scene, 0.01, fish_count=2, frequency=np.array([2.0, 1000.0]))


def test_a_runs_scene_json_loads_as_its_scene(tmp_path):
    scene = load_scene("light_seek.toml")
    (tmp_path / "scene.json").write_text(scene.to_json(indent=1))
    assert load_scene(tmp_path / "scene.json") == scene
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene(tmp_path / "bad.json")
    with pytest.raises(SceneError, match="is a directory"):
        load_scene(tmp_path)
