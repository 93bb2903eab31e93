"""Warp kernels and functions of warpfish, one physical concern per module.

Per-element physics lives in ``wp.func``s, grouped by concern:

- :mod:`.rigid`: rigid-body kinematics (quaternion integration, world inertia, velocities
  recovered from poses);
- :mod:`.muscles`: damped spring muscles;
- :mod:`.hinges`: hinge angle, elastic and damping torques;
- :mod:`.hydrodynamics`: buoyancy and implicit pressure drag / skin friction;
- :mod:`.capacity`: the most plates and muscles per fish (the kernel's local arrays; no Warp);
- :mod:`.enums`: the enumerations shared with the host (joint type, drive waveform,
  activation, proprioception), ``IntEnum``s that kernels spell by member name;
- :mod:`.fish_model`: ``FishModel``, the struct of model arrays every kernel reads;
- :mod:`.integrate`: loads on the plates of one fish and the predict step;
- :mod:`.joints`: the direct joint solve (Newton steps of the whole joint loop of one fish,
  block tridiagonal in-plane and out-of-plane systems).

Kernels compose them (each Warp module with a kernel is compiled once, so there are few):

- :mod:`.substep`: ``simulate_fish`` -- any number of whole substeps of one fish per thread,
  in one launch, the fish held in local arrays (threads: ``fish_id``);
- :mod:`.drive`: ``advance_clock`` -- the clock of the drive and of the brain on the device
  (one thread); the drive itself (the ``Drive`` struct, ``drive_rest_length``) is evaluated
  inside ``simulate_fish``;
- :mod:`.sensor`, :mod:`.brain`: the photosensor and the neural network, ``brain_control``
  (threads: ``fish_id``), which takes ``FishModel`` and the brain's own structs (``Network``,
  ``Sensor``, ``Episode``, ``BrainData``).

Kernels take their parameters grouped in ``wp.struct``s (the model, the drive, the brain):
the model first, then what they read, then what they write. The host builds each struct once
(``Model.kernel_model``, ``OpenLoopDrive.kernel_drive``, the structs of ``Brain``).
"""
