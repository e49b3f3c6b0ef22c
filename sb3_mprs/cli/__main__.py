"""``python -m sb3_mprs.cli``: the ``sb3-mprs`` command."""

import sys

from sb3_mprs.cli import main

sys.exit(main())
