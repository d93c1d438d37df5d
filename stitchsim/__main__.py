"""``python -m stitchsim ...`` = ``stitchsim ...`` (the command-line interface)."""

import sys

from stitchsim.cli import main

sys.exit(main())
