import wldm  # noqa: F401  (selects the headless OpenGL backend before mujoco is imported)
