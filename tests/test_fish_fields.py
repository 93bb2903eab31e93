"""The one table of the fish's fields (warpfish.fish_fields): the description, the model and the
kernel struct are made from it, so their fields are the table's rows, and each derived row names
a function that exists."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest
import warp as wp

import warpfish
from warpfish.fish_fields import FISH_FIELDS, VECTOR_SHAPES, fields_of
from warpfish.kernels.fish_model import WARP_DTYPES, FishModel
from warpfish.trajectory import FishDescription


def _resolve(dotted: str):
    """The object a dotted name (module, then attributes) names."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_every_derived_row_names_a_function_that_exists():
    derived = [f for f in FISH_FIELDS if f.derived_by]
    assert len(derived) >= 25
    for f in derived:
        assert callable(_resolve(f.derived_by)), (f.name, f.derived_by)
    assert all(f.stored or f.derived_by for f in FISH_FIELDS)


def test_the_kernel_struct_is_the_tables_kernel_rows_in_order():
    rows = fields_of(kernel=True)
    assert list(FishModel.vars) == [f.kernel for f in rows]
    for f in rows:
        var, dtype = FishModel.vars[f.kernel], WARP_DTYPES[f.dtype]
        if f.element in ("fish", "world"):
            assert wp.types.types_equal(var.type, dtype), f.name
        else:
            assert wp.types.types_equal(var.type.dtype, dtype) and var.type.ndim == 1 + len(f.dims), f.name
    assert FishModel.vars["drag_coefficient"].type.ndim == 3 and FishModel.vars["drag_length"].type.ndim == 2
    # the three fields whose kernel name is not the row's: the body's mass and inertia
    renamed = {f.name: f.kernel for f in rows if f.kernel != f.name}
    assert renamed == {"plate_body_inv_mass": "plate_inv_mass", "plate_body_inertia": "plate_inertia",
                       "plate_body_inv_inertia": "plate_inv_inertia"}  # fmt: skip


def test_the_description_is_the_tables_stored_rows_and_the_file_holds_them(tmp_path):
    stored = [f.name for f in fields_of(stored=True)]
    assert [f.name for f in dataclasses.fields(FishDescription)] == stored
    scene = warpfish.load_scene("fukumoto2009.toml")
    d = warpfish.fish_builder(scene).describe()
    keys = d.arrays()
    assert {k.removeprefix("fish/") for k in keys} == (set(stored) - {"plate_mesh"}) | {
        "mesh_vertices", "mesh_faces", "mesh_vertex_count", "mesh_face_count"}  # fmt: skip
    counts = {"plate": d.plate_count, "joint": d.joint_count, "muscle": d.muscle_count, "side": d.side_count}
    for f in fields_of(stored=True):
        if f.dtype in ("str", "label", "mesh") or f.element == "fish":
            continue
        assert getattr(d, f.name).shape == f.host_shape(counts[f.element]), f.name
        assert getattr(d, f.name).dtype == (np.int64 if f.dtype == "int" else np.float64), f.name
    back = FishDescription.from_arrays(keys)
    for name in stored:
        if name != "plate_mesh":
            np.testing.assert_array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(d, name)), err_msg=name)


def test_the_model_holds_the_tables_model_rows_with_their_shapes_and_dtypes():
    scene = warpfish.load_scene("fukumoto2009.toml")
    model = warpfish.build_model(scene, "cpu")
    L, H = scene.water.quadrature
    counts = {"plate": model.plate_count, "joint": model.joint_count, "muscle": model.muscle_count}
    assert set(model.arrays) == {f.name for f in fields_of(model=True)}
    for f in fields_of(model="device"):
        a = getattr(model, f.name)
        assert isinstance(a, wp.array) and wp.types.types_equal(a.dtype, WARP_DTYPES[f.dtype]), f.name
        assert a.shape == (counts[f.element], *({"L": L, "H": H}[d] for d in f.dims)), f.name
        assert a.numpy().shape == f.host_shape(counts[f.element], {"L": L, "H": H}), f.name
    for f in fields_of(model="device", stored=True):  # the device copy is the description's value in float32
        value = getattr(model.description, f.name)
        if f.dtype == "label":
            value = [int(warpfish.kernels.enums.JointType.parse(v)) for v in value]
        np.testing.assert_array_equal(getattr(model, f.name).numpy(), np.asarray(value).astype(
            np.int32 if f.dtype in ("int", "label") else np.float32), err_msg=f.name)  # fmt: skip
    with pytest.raises(AttributeError, match="plate_contact_radius"):
        model.plate_contact_radius  # noqa: B018 (no such row: no such attribute)
    assert all(f.dtype in VECTOR_SHAPES for f in FISH_FIELDS)


def test_the_kernel_struct_shares_the_models_arrays_and_derives_the_rest():
    model = warpfish.build_model(warpfish.load_scene("fukumoto2009.toml"), "cpu")
    k = model.kernel_model
    for f in fields_of(kernel=True, model="device"):
        assert getattr(k, f.kernel) is model.arrays[f.name], f.name  # one copy on the device
    for f in fields_of(kernel=True):
        if f.model is None and f.element not in ("fish", "world"):
            assert getattr(k, f.kernel).shape[0] == {"plate": model.plate_count, "joint": model.joint_count}[f.element]
    inv_m = model.plate_body_inv_mass.numpy().astype(np.float64)
    np.testing.assert_array_equal(k.drag_mass.numpy()[:, 0], (1.0 / inv_m[:, 1]).astype(np.float32))
