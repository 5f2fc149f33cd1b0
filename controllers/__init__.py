"""The paper's algorithms as pure numpy/scipy/osqp code (no simulator imports).

Modules: :mod:`params` (geometry and joint ranges from the parameter source),
:mod:`geometry` (frames, FK), :mod:`frames` (planar poses and points, angle wrapping),
:mod:`stride` (Eq. 1-4), :mod:`limb` (Eq. 6-11), and the planning, MPC and gait
modules built on them.
"""
