"""The hypothesis settings of the fuzz tests: 1000 cases each, or ``RFMPC_FUZZ_CASES``.

``RFMPC_FUZZ_CASES=100000 python -m pytest -k fuzz tests/deploy tests/rfmpc`` runs them at volume.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

FUZZ_CASES = int(os.environ.get("RFMPC_FUZZ_CASES", "1000"))
FUZZ = settings(max_examples=FUZZ_CASES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
"""Cases per fuzz test, no deadline (the first call compiles kernels)."""
