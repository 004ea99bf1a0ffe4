import sys

from navol.cli import main

sys.exit(main())
