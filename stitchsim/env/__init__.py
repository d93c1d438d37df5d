"""The Gymnasium environment of the stitch: ``StitchEnv``, registered as
``stitchsim/Stitch-v0``.

``import stitchsim.env`` registers it (gymnasium is the optional ``rl`` extra; plain
``import stitchsim`` does not import this package), then
``gymnasium.make("stitchsim/Stitch-v0", scenario="scenarios/block_10x10.toml")``; or,
without the import, ``gymnasium.make("stitchsim.env:stitchsim/Stitch-v0")``.
"""

from __future__ import annotations

import gymnasium

from stitchsim.env.policies import aim_policy
from stitchsim.env.stitch_env import (
    AIM_MISS_WEIGHT,
    DEFAULT_SCENARIO,
    GRASP_OBSERVATION_FIELDS,
    MAX_CENTRE_MOVE_MM,
    MAX_GRASP_MOVE_MM,
    OBSERVATION_FIELDS,
    StitchEnv,
    observation_field,
)

ENV_ID = "stitchsim/Stitch-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="stitchsim.env.stitch_env:StitchEnv")

__all__ = ["AIM_MISS_WEIGHT", "DEFAULT_SCENARIO", "ENV_ID", "GRASP_OBSERVATION_FIELDS",
           "MAX_CENTRE_MOVE_MM", "MAX_GRASP_MOVE_MM", "OBSERVATION_FIELDS", "StitchEnv",
           "aim_policy", "observation_field"]
