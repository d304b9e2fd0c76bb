"""``python -m crestrl``: the command line.

Guarded, because the local executor's spawned workers import the main module again
(as ``__mp_main__``), and must not run the command a second time.
"""

import sys

from crestrl.cli import main

if __name__ == "__main__":
    sys.exit(main())
