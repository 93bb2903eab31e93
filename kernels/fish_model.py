"""``FishModel``: the device view of a :class:`warpfish.Model` that the kernels read, one
``wp.struct`` (as MuJoCo Warp passes its ``Model``), shared by every fish of the batch.

Its fields are the rows of :data:`warpfish.fish_fields.FISH_FIELDS` that name a ``kernel``
field, in the table's order, with the table's dtype: an array of one entry per plate, joint or
muscle (``wp.array2d`` / ``wp.array3d`` with the drag points' extra dimensions), a value for
a ``fish`` or ``world`` row. The table gives each field's unit and meaning and the function
that derives it; :attr:`warpfish.Model.kernel_model` fills the struct (the model's own device
arrays where the model holds the field, the derived constants computed once, in float64 from
the float32 values the kernels hold, so that no substep recomputes them).
"""

import warp as wp

from warpfish.fish_fields import fields_of

from .enums import JointType

wp.set_module_options({"enable_backward": False})

# Module-level names of :class:`.enums.JointType` members, for the kernels that import them
# from here (a bare ``IntEnum`` member bound to a module name is not an ``int`` constant to
# Warp; ``JointType.HINGE`` spelled in a kernel is).
JOINT_FIXED = wp.constant(int(JointType.FIXED))
JOINT_HINGE = wp.constant(int(JointType.HINGE))


WARP_DTYPES = {"float": float, "int": int, "label": int, "vec2": wp.vec2, "vec3": wp.vec3, "vec4": wp.vec4,
                "quat": wp.quat, "mat33": wp.mat33}  # fmt: skip
"""The Warp type of each dtype of the table (a joint type ``label`` is its ``JointType`` value)."""


def _annotation(f):
    """The struct field's type of the table row ``f``."""
    dtype = WARP_DTYPES[f.dtype]
    if f.element in ("fish", "world"):
        return dtype
    return wp.array(dtype=dtype, ndim=1 + len(f.dims))


FishModel = wp.struct(
    type(
        "FishModel",
        (),
        {
            "__annotations__": {f.kernel: _annotation(f) for f in fields_of(kernel=True)},
            "__module__": __name__,
            "__qualname__": "FishModel",
            "__doc__": "The model arrays every kernel reads (:data:`warpfish.fish_fields.FISH_FIELDS`).",
        },
    )
)
