"""`sketchsweep trial` with v_phi's output layer zero at init, so v = 0 for every seed.

    python scripts/probe_value_init.py trial --setting complete --seed 0 ... --out DIR

A probe of docs/results.md (why complete collapses into waiting under bootstrap_last and
timeout_reward 0), not a feature: the arguments are those of `python -m sketchsweep trial`.
"""

from __future__ import annotations

import sys

import torch

from sketchsweep.cli import main
from trainables import value

_init = value.ValueNet.__init__


def _zero_output_init(self, *args, **kwargs):
    _init(self, *args, **kwargs)
    with torch.no_grad():
        self.mlp[-1].weight.zero_()
        self.mlp[-1].bias.zero_()


if __name__ == "__main__":
    value.ValueNet.__init__ = _zero_output_init
    sys.exit(main(sys.argv[1:]))
