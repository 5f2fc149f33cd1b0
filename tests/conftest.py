"""Test-suite setup shared by every test module."""

import os

# Offscreen rendering: EGL unless the caller chose a backend (as `make test` does). This
# must happen before the first `import mujoco`.
os.environ.setdefault("MUJOCO_GL", "egl")
