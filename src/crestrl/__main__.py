import sys

from crestrl.cli import main

sys.exit(main())
