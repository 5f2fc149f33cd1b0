"""Test-suite setup shared by every test module."""

import os

from hypothesis import settings

# Offscreen rendering: EGL unless the caller chose a backend (as `make test` does). This
# must happen before the first `import mujoco`.
os.environ.setdefault("MUJOCO_GL", "egl")

# Hypothesis draws the same examples on every run (derandomize, no example database), so
# a test that fails once fails every time, in CI, on a developer's machine and under
# `make mutation`: whether a bug is caught never depends on the seed. HYPOTHESIS_PROFILE=
# explore draws fresh random examples (and keeps failing ones in .hypothesis/) when
# looking for new failures; a failure found that way becomes a deterministic test.
settings.register_profile("deterministic", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))
