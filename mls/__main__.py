import sys

from mls.cli import main

sys.exit(main())
