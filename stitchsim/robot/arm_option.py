"""``--robot panda|psm``: the command-line choice of arm, shared by ``feasibility`` and
``render``; it overrides the scenario's ``[robot] kind``."""

from __future__ import annotations

import argparse

ARM_KINDS = ("panda", "psm")


def add_robot_argument(p: argparse.ArgumentParser) -> None:
    """Add ``--robot panda|psm`` to ``p`` (default None: the scenario's kind).

    Args:
        p: the subcommand's parser.
    """
    p.add_argument("--robot", choices=ARM_KINDS, default=None,
                   help="the arm(s): the Franka Panda or the dVRK PSM through a port "
                        "(default: the scenario's [robot] kind, else panda)")


def apply_robot_argument(scenario, kind: str | None):
    """The scenario with its ``[robot]`` kind set to ``kind``.

    Args:
        scenario: a ``Scenario``.
        kind: "panda", "psm" or None (the scenario unchanged).

    Returns:
        The scenario, or a copy whose ``robot`` has arm kind ``kind``.
    """
    if kind is None:
        return scenario
    from stitchsim.robot.config import with_arm_kind

    return scenario.replace(robot=with_arm_kind(scenario.robot, kind))
