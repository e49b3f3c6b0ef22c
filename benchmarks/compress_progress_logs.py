"""Compress SB3's training log of every finished run of results folders: ``progress.csv`` -> ``progress.csv.gz``.

The runner compresses a run's log when the run finishes; this converts folders made before that, or
copied in from elsewhere.  Idempotent: a folder already converted is left as it is.  Runs still in
progress (``runs/<run_id>.partial/``) are skipped.  See :mod:`sb3_mprs.experiments.progress_log`.

    python benchmarks/compress_progress_logs.py results/calibrated_5m [more results folders]
"""

from __future__ import annotations

import sys

from sb3_mprs.experiments.progress_log import main

if __name__ == "__main__":
    sys.exit(main())
