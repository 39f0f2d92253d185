import sys

from lhgs.cli import main

sys.exit(main())
