"""``python -m cz150_marl.baselines.uic``: the command line of :mod:`cz150_marl.baselines.uic.cli`.

The guard matters: ``synthesize --jobs N`` starts "spawn" worker processes, which import this
module again as ``__mp_main__``.
"""

from cz150_marl.baselines.uic.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
