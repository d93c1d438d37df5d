"""``python -m stitchsim.cli ...`` = ``stitchsim ...``."""

import sys

from stitchsim.cli import main

sys.exit(main())
