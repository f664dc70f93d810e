import sys

from laserpose.cli import main

sys.exit(main())
