"""Where the files shipped with the package lie: the robot models and the paper scenarios.

They are package data (``stitchsim/models/*.xml``, ``stitchsim/scenarios/**/*.toml`` in a
wheel), found through ``importlib.resources`` so an installed copy finds them as a checkout
does. In the repository ``stitchsim/models`` and ``stitchsim/scenarios`` are links to the
top-level ``models/`` and ``scenarios/``, which stay the one copy that is edited. pip installs
a package as files, so these are paths MuJoCo can open (``<include>`` resolves beside them).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

MODELS_DIR = Path(str(files("stitchsim") / "models"))
"""The MJCF files: ``panda.xml``, ``scene_template.xml``, ``scene.xml``."""
SCENARIOS_DIR = Path(str(files("stitchsim") / "scenarios"))
"""The paper's four objects (``block_10x10.toml`` ... ``block_3x10.toml``) and the others."""
