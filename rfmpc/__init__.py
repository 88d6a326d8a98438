"""RF-MPC: representation-free model predictive control for quadrupeds (Ding et al., T-RO 2021).

Importing the package sets ``OMP_NUM_THREADS=1`` unless the process already chose a value:
proxsuite's OpenMP threads made the (small, dense) MPC solves slower at the tail (N = 6 p99 868 us
with two threads against 700 us with one, measured with ``python -m rfmpc.bench``) and added
run-to-run differences to their results. Import rfmpc before anything that loads proxsuite or an
OpenMP runtime for this to take effect.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
