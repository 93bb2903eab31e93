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
    model = warpfish.build_model(scene, "cpu")
    rest = model.rest_poses()[0]
    pos, quat = rest[:, :3], rest[:, 3:]
    a, b = model.muscle_plate_a.numpy(), model.muscle_plate_b.numpy()
    pa = pos[a] + warpfish.geometry.quat_rotate(quat[a], model.muscle_anchor_a.numpy().astype(np.float64))
    pb = pos[b] + warpfish.geometry.quat_rotate(quat[b], model.muscle_anchor_b.numpy().astype(np.float64))
    lengths = np.linalg.norm(pb - pa, axis=1)
    expected = np.repeat(scene.muscles.natural_lengths, 2)
    np.testing.assert_allclose(lengths, expected, atol=2e-7)
    # the muscles are crossed: a-b and c-d of a pair intersect in the middle
    assert np.all(np.sign((pa[0::2] - pb[1::2])[:, 1]) != np.sign((pa[1::2] - pb[0::2])[:, 1]))
    # and the loop is closed at rest
    assert joint_errors(model, pos, quat).max() < 1e-7


def test_paper_plates():
    scene = load_scene(PAPER)
    model = warpfish.build_model(scene, "cpu")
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
    plain = scene.to_dict()
    for table, fields in SCHEMA.items():
        for key, field in fields.items():
            if not field.required:
                value = getattr(getattr(scene, table), key)
                assert value == (_tuples(field.default) if isinstance(field.default, list) else field.default)
                assert plain[table][key] == field.default


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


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
        warpfish.build_model(load_scene(path), "cpu")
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


@pytest.mark.parametrize("table", ["solver", "gpu"])
def test_removed_kernel_key_is_refused_in_one_line(tmp_path, capsys, table):
    """A scene of an earlier version that still gives ``[solver] kernel`` or ``[gpu] kernel``
    (the choice of solver kernel, now one kernel): one line on stderr naming the file, the
    table and the key and saying to delete it, exit status 2, no traceback; from Python a
    ``SceneError`` with the same words. An unknown key that never existed keeps the message
    that lists the known keys."""
    text = (PAPER.parent / "light_seek.toml").read_text()
    assert "kernel" not in text  # the shipped scenes have no such line
    path = _write(tmp_path, text.replace(f"[{table}]\n", f'[{table}]\nkernel = "fish"\n', 1))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert (
        str(info.value)
        == f"{path}: [{table}] kernel was removed: {warpfish.scene.REMOVED_KEYS[table, 'kernel']}; delete the line"
    )
    for command in (
        ["simulate", str(path), "--out", str(tmp_path / "o")],
        ["evolve", str(path), "--out", str(tmp_path / "e")],
    ):
        assert warpfish.cli.main(command) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"[{table}] kernel was removed" in err and "delete the line" in err, err
        assert str(path) in err and "Traceback" not in err
    assert not (tmp_path / "o").exists() and not (tmp_path / "e").exists()
    typo = _write(tmp_path, text.replace(f"[{table}]\n", f"[{table}]\nkernels = 1\n", 1))
    with pytest.raises(SceneError, match=rf"\[{table}\] kernels: unknown key \(known: "):
        load_scene(typo)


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


def test_sections_are_typed_frozen_and_made_from_the_schema():
    """Every table is a frozen dataclass made from SCHEMA: its keys are the schema's, lists are
    tuples, a value cannot be changed, and a section built directly is checked like a file's."""
    import dataclasses

    from warpfish.scene import SECTIONS, Field, SolverSection, WaterSection, _section_class

    scene = load_scene(PAPER)
    for table, cls in SECTIONS.items():
        section = getattr(scene, table)
        assert isinstance(section, cls) and [f.name for f in dataclasses.fields(cls)] == list(SCHEMA[table])
    assert scene.solver.dt == 0.0005 and scene.water.density == 1000.0 and scene.evolution.population == 48
    assert scene.water.quadrature == (4, 2) and isinstance(scene.body.plate_widths, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.solver.dt = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.solver = SolverSection()
    assert WaterSection().to_dict() == {k: f.default for k, f in SCHEMA["water"].items()}  # the schema's defaults
    with pytest.raises(SceneError, match=r"^\[water\] density: must be > 0, got -1.0$"):
        WaterSection(density=-1.0)
    with pytest.raises(SceneError, match=r"^\[body\] plate_widths: missing \(required, unit m\)$"):
        SECTIONS["body"]()
    # a key added to the schema is all a section needs
    schema = {**SCHEMA["solver"], "relaxation": Field("float", 1.0, "-", "a new key", lambda v: None)}
    new = _section_class("solver", schema)
    assert new().relaxation == 1.0 and new(relaxation=2).relaxation == 2.0


def test_replace_and_override_check_the_change_and_leave_the_scene_alone():
    scene = load_scene(PAPER)
    faster = scene.replace("drive", frequency=3.0)
    assert faster.drive.frequency == 3.0 and scene.drive.frequency == 2.0
    assert faster.path == f"{PAPER} ([drive] frequency = 3.0)" and faster.body is scene.body
    assert scene.replace("drive", frequency=2.0) is scene  # nothing changed: nothing made, nothing checked
    with pytest.raises(SceneError, match=r"\(\[drive\] frequncy = 3.0\): \[drive\] frequncy: unknown key"):
        scene.replace("drive", frequncy=3.0)
    with pytest.raises(SceneError, match=r"^--amplitude 5.0: \[drive\] amplitude: must be in \[0, 1\), got 5.0$"):
        scene.override("--amplitude", "drive", "amplitude", 5.0)
    with pytest.raises(SceneError, match=r"^--frequency 1500.0: \[drive\] frequency: .* Nyquist"):
        scene.override("--frequency", "drive", "frequency", 1500.0)  # the rules across tables too
    assert warpfish.scene_from_dict(scene.to_dict(), "again") == scene


def test_rules_within_a_table_are_checked_when_the_scene_is_read(tmp_path):
    """The brain's and the evolution's own combinations are refused at load, naming file and key,
    not when a brain or a strategy is built."""
    for table, keys, field, words in (
        ("brain", "hidden = []\nrecurrence = 'elman'", "[brain] recurrence", "needs at least one hidden layer"),
        ("brain", "clock_frequency = [4.0, 0.5]", "[brain] clock_frequency", "needs low < high"),
        ("evolution", "strategy = 'openai_es'\npopulation = 47", "[evolution] population", "even population"),
        ("evolution", "islands = 5", "[evolution] islands", "must divide the population"),
    ):
        path = _write(tmp_path, f"{BASE}[{table}]\n{keys}\n")
        with pytest.raises(SceneError) as info:
            load_scene(path)
        assert str(info.value).startswith(f"{path}: {field}: ") and words in str(info.value), info.value


def test_a_scene_pickles_as_it_is_and_a_worker_checks_nothing_again(monkeypatch):
    """Workers receive the scene pickled: unpickling it, and building an evaluator on it (the
    evolution scene already), runs no scene check."""
    import pickle

    from warpfish.evaluate import Evaluator, evolution_scene

    scene = evolution_scene(load_scene("light_seek.toml"))
    assert evolution_scene(scene) is scene
    sent = pickle.dumps(scene)
    checks = []
    monkeypatch.setattr(warpfish.scene, "_cross_checks", lambda s: checks.append(s))
    received = pickle.loads(sent)
    assert received == scene and received.path == scene.path
    ev = Evaluator(received, 2, 1, "cpu")
    assert checks == [] and ev.scene is received
    assert not hasattr(ev.brain, "scene") and ev.brain.sensor is received.sensor  # the brain holds its sections
    warpfish.scene_from_dict(scene.to_dict())
    assert len(checks) == 1  # a load does check (here, the stand-in)
