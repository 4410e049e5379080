"""compare_revisions.sh's summary: lines "REV KIND BATCH: VALUE ..." on stdin, the median
VALUE of each (KIND, BATCH) and the values of every round on stdout."""

import statistics
import sys

vals: dict = {}
for line in sys.stdin:
    f = line.split()
    vals.setdefault((f[1], int(f[2].rstrip(":"))), []).append(float(f[3]))
for (kind, batch), v in sorted(vals.items()):
    rounds = ", ".join(f"{x:.3f}" for x in v)
    print(f"  {kind} {batch:>6}: median {statistics.median(v):.3f} (rounds: {rounds})")
