"""The bench (``sketchsweep bench``): how fast one training iteration is, where its time goes,
and how it compares with a straightforward implementation of the same iteration.

``measure.bench`` runs it all; ``timing`` holds the timers, ``split`` the split of an
iteration, ``baseline`` the straightforward iteration, ``report`` the text report. The
command line is ``sketchsweep/benchcmd.py``. torch is imported inside the functions:
``sketchsweep --help`` registers the command and must stay fast.
"""

from trainables.bench.measure import SCALE_BATCHES, SCALE_CANVASES, bench
from trainables.bench.report import format_report

__all__ = ["SCALE_BATCHES", "SCALE_CANVASES", "bench", "format_report"]
