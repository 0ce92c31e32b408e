"""Before any test module imports mujoco: ``m3imic_sim`` sets the headless MUJOCO_GL."""

import m3imic_sim  # noqa: F401
