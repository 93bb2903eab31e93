"""Warp kernels and functions of warpfish, one physical concern per module.

Per-element physics lives in ``wp.func``s, grouped by concern:

- :mod:`.rigid`: rigid-body kinematics (quaternion integration, world inertia, velocities
  recovered from poses);
- :mod:`.muscles`: damped spring muscles;
- :mod:`.hinges`: hinge angle, elastic and damping torques;
- :mod:`.hydrodynamics`: buoyancy and implicit pressure drag / skin friction;
- :mod:`.joints`: XPBD positional and angular joint constraints.

Kernels compose them (each Warp module with a kernel is compiled once, so there are few):

- :mod:`.integrate`: ``integrate_plates`` -- forces and the predicted pose of every plate
  (threads: ``fish_id, plate_id``);
- :mod:`.joints`: ``solve_joints`` -- Gauss-Seidel XPBD joint projection and the velocity
  update of one fish (threads: ``fish_id``);
- :mod:`.drive`: ``open_loop_drive`` -- the paper's alternating muscle drive
  (threads: ``fish_id, muscle_id``).
"""
