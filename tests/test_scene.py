"""Scene files: the paper's outline, defaults, and clear errors for bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import warpfish
import warpfish.cli
from warpfish.analysis import joint_errors
from warpfish.scene import SCHEMA, SceneError, load_scene

PAPER = Path(warpfish.scene.default_scene_path())


def test_every_muscle_is_at_natural_length_in_the_straight_pose():
    scene = load_scene(PAPER)
    model = warpfish.build_model(scene, 1, "cpu")
    rest = model.rest_poses()[0]
    pos, quat = rest[:, :3], rest[:, 3:]
    a, b = model.muscle_plate_a.numpy(), model.muscle_plate_b.numpy()
    pa = pos[a] + warpfish.geometry.quat_rotate(quat[a], model.muscle_anchor_a.numpy().astype(np.float64))
    pb = pos[b] + warpfish.geometry.quat_rotate(quat[b], model.muscle_anchor_b.numpy().astype(np.float64))
    lengths = np.linalg.norm(pb - pa, axis=1)
    expected = np.repeat(scene["muscles"]["natural_lengths"], 2)
    np.testing.assert_allclose(lengths, expected, atol=2e-7)
    # the muscles are crossed: a-b and c-d of a pair intersect in the middle
    assert np.all(np.sign((pa[0::2] - pb[1::2])[:, 1]) != np.sign((pa[1::2] - pb[0::2])[:, 1]))
    # and the loop is closed at rest
    assert joint_errors(model, pos, quat).max() < 1e-7


def test_paper_plates():
    scene = load_scene(PAPER)
    model = warpfish.build_model(scene, 1, "cpu")
    widths = np.array([60, 90, 50, 30, 20, 50]) * 1e-3
    np.testing.assert_allclose(model.plate_mass.numpy(), np.tile(widths * 0.1 * 0.005 * 1000.0, 2), rtol=1e-6)
    # full inertia tensor of a 60 x 5 x 100 mm box about its centre, plate frame
    m = 0.03
    expected = np.diag([m * (0.005**2 + 0.1**2), m * (0.06**2 + 0.1**2), m * (0.06**2 + 0.005**2)]) / 12
    np.testing.assert_allclose(model.plate_inertia.numpy()[0], expected, rtol=1e-5)
    assert model.joint_count == 12 and model.muscle_count == 8
    assert list(model.joint_type.numpy()).count(1) == 10
    h = warpfish.fish.scene_outline(scene).half_widths
    assert h[1] * h[2] == pytest.approx((0.096**2 - 0.090**2) / 4)
    assert 0.29 < model.body_length < 0.30


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


BASE = """
[body]
plate_widths = [0.060, 0.090, 0.050, 0.030, 0.020, 0.050]
plate_density = 1000.0
[muscles]
natural_lengths = [0.096, 0.061, 0.037, 0.023]
"""


def test_minimal_scene_takes_the_defaults(tmp_path):
    scene = load_scene(_write(tmp_path, BASE))
    for table, fields in SCHEMA.items():
        for key, field in fields.items():
            if not field.required:
                assert scene[table][key] == field.default


@pytest.mark.parametrize(
    "edit, field, words",
    [
        (("plate_density = 1000.0", "plate_density = -5.0"), "[body] plate_density", "> 0"),
        (("plate_widths = [0.060, 0.090, 0.050, 0.030, 0.020, 0.050]\n", ""), "[body] plate_widths", "missing"),
        (("plate_density = 1000.0", "plate_density = 1000.0\nplate_colour = 3"), "[body] plate_colour", "unknown"),
        (("plate_density = 1000.0", "plate_density = nan"), "[body] plate_density", "finite"),
        (("[muscles]", "[water]\ndensity = inf\n[muscles]"), "[water] density", "finite"),
        (("natural_lengths = [0.096", "natural_lengths = [0.085"), "[body]/[muscles]", "exceed the plate width"),
        (("[muscles]", "[drive]\nwaveform = 'triangle'\n[muscles]"), "[drive] waveform", "one of"),
        (("[muscles]", "[solver]\niterations = 2.5\n[muscles]"), "[solver] iterations", "integer"),
        (("[muscles]", "[oceans]\n[muscles]"), "[oceans]", "unknown table"),
    ],
)
def test_bad_scene_names_file_and_field(tmp_path, edit, field, words):
    path = _write(tmp_path, BASE.replace(*edit))
    with pytest.raises(SceneError) as info:
        warpfish.build_model(load_scene(path), 1, "cpu")
    msg = str(info.value)
    assert str(path) in msg and field in msg and words in msg, msg


def test_unparseable_scene(tmp_path):
    path = _write(tmp_path, "[body\nplate_widths = ")
    with pytest.raises(SceneError, match="not valid TOML") as info:
        load_scene(path)
    assert str(path) in str(info.value)


def test_cli_reports_bad_scene_without_traceback(tmp_path, capsys):
    path = _write(tmp_path, BASE.replace("plate_density = 1000.0", "plate_density = -1.0"))
    assert warpfish.cli.main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "plate_density" in err and str(path) in err and "Traceback" not in err


def test_schema_documents_every_key():
    for fields in SCHEMA.values():
        for key, field in fields.items():
            assert field.unit and field.doc, key
            if isinstance(field.default, float):
                assert math.isfinite(field.default)


def test_docs_scene_table_matches_the_schema():
    page = (Path(__file__).resolve().parents[1] / "docs" / "scene.md").read_text()
    table = page.split("<!-- scene-table -->")[1].split("<!-- /scene-table -->")[0].strip()
    assert table == warpfish.scene.schema_markdown()


def test_a_batch_beyond_float32_reach_is_refused_and_one_start_is_not():
    """65,536 fish 0.5 m apart would put the last one 33 km out, where float32 positions
    resolve 4 mm (on an H100, 2^20 of them turned non-finite): refused, naming ``[fish]
    spacing``; the limit is exact (129 fish 0.5 m apart end at y = 64 m, 130 do not fit); the
    same batch at one start (spacing 0) is laid out, every fish at the nose."""
    from warpfish.fish import fish_origins
    from warpfish.scene import FLOAT32_REACH

    scene = load_scene(PAPER)
    with pytest.raises(SceneError, match=r"\[fish\] spacing: 65536 fish 0.5 m apart .* 32,768 m"):
        fish_origins(scene, 65536)
    last = int(FLOAT32_REACH / scene["fish"]["spacing"]) + 1  # the fish whose start is y = 64 m
    assert fish_origins(scene, last)[-1, 1] == FLOAT32_REACH
    with pytest.raises(SceneError, match=r"\[fish\] spacing"):
        warpfish.build_model(scene, last + 1, "cpu")
    with pytest.raises(SceneError, match=r"\[fish\] position: 100 m from the origin"):
        fish_origins(scene.replace("fish", position=[100.0, 0.0, -1.0]), 1)
    one_start = fish_origins(scene.replace("fish", spacing=0.0), 65536)
    np.testing.assert_array_equal(one_start[:, :3], np.broadcast_to(scene["fish"]["position"], (65536, 3)))
