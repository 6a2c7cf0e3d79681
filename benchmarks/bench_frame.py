"""Moved to ``clipgi bench`` (src/clipgi/bench/): the seed's per-frame breakdown, rays/s vs Embree, memory,
first frame and the Mitsuba comparison. This wrapper passes its arguments on:

    python benchmarks/bench_frame.py --quality low medium --scene village --frames 120
"""

from __future__ import annotations

import sys

from clipgi.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
