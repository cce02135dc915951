import torch

import wldm  # noqa: F401  (selects the headless OpenGL backend before mujoco is imported)

# Test models are tiny: one intra-op thread is fastest, and it avoids OpenMP
# spin-waiting when env worker processes share the two cores.
torch.set_num_threads(1)
