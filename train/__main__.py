"""``python -m train ALGO ...``: PPO and SAC through :mod:`train.cli`; ``python -m train es ...``, the
evolution strategy of :mod:`train.es` (a gait table with its own options)."""

import sys

from train.cli import main

if __name__ == "__main__":
    if sys.argv[1:2] == ["es"]:
        from train.es import main as es_main

        sys.exit(es_main(sys.argv[2:], prog="python -m train es"))
    sys.exit(main())
