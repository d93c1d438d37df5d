"""Robot settings of a scenario (the ``[robot]`` table) and their validation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stitchsim.config import check_dataclass, read_dataclass, setting
from stitchsim.errors import InputError

DEFAULT_BASE_OFFSET_MM: tuple[float, float, float] = (-550.0, -300.0, -450.0)
"""Default arm base position relative to the tissue origin, tissue axes (x_t, y_t, n_t), mm.

The arm stands on a pedestal 0.3 m below the table top, 0.45 m in front of the block's
mid-plane on the robot side (-n_t) and 0.55 m toward the free edge (-x_t): it reaches the
bite diagonally, which keeps joints 1-6 more than 1 rad inside their ranges for a
default stitch on 100 x 30 mm and 100 x 100 mm blocks (see the module docstring of
stitchsim.robot.scene for why the base is not on the table top).
"""

DEFAULT_BASE_YAW_DEG = 52.0
"""Default base yaw (deg): its x axis points from the base toward the default bite point."""

BASE_OFFSET_LIMIT_MM = 3000.0
"""Largest accepted |component| of base_offset_mm (mm)."""
#: Largest accepted |component| of a shaft direction (any length: it is normalised).
SHAFT_DIRECTION_LIMIT = 1000.0

STEP_TIME_LIMIT_S = 60.0
"""Longest accepted time per insertion step (s)."""

GRASP_FROM_SWAGE_MAX_RAD = math.pi / 2.0
"""The grasp must lie on the back half of the needle: 0 < grasp_from_swage_rad <= pi/2."""

DEFAULT_GRASPER_BASE_OFFSET_MM: tuple[float, float, float] = (-550.0, 0.0, 350.0)
"""Default base of the second arm (the forceps), tissue axes (x_t, y_t, n_t), mm.

Across the table from the needle arm: 0.35 m behind the block's mid-plane (+n_t, the far
side; the needle arm is 0.45 m in front of it) and, like the needle arm, 0.55 m toward the
free edge (-x_t), beyond the table's end, on a pedestal up to the table top (y_t = 0). The
forceps come down on the top surface from above the free-edge side; from here they reach a
grasp next to the exit (x_t a few mm below the bite) with every joint more than 0.69 rad
inside its range on 100 x 30 and 100 x 100 mm blocks (a scan of base positions and yaws,
see the closing note of the two-arm work), and the arms stay apart."""

DEFAULT_GRASPER_BASE_YAW_DEG = 130.0
"""Default yaw of the second arm's base (deg): its x axis points about toward the bite."""

ARM_KINDS = ("panda", "psm")
"""The arms a scenario can use: the Franka Panda (default) or the dVRK PSM."""

DEFAULT_PORT_MM: tuple[float, float, float] = (25.0, 150.0, -100.0)
"""Default port (the PSM's remote centre of motion), tissue coordinates (x_t, y_t, n_t), mm:
above the default bite centre (x_t = 25 mm), 150 mm above the block's bottom, 100 mm in
front of its mid-plane on the robot side (-n_t), so that the shaft comes down toward the
needle from the near side and the jaws reach the needle along its axis n_t."""

DEFAULT_GRASPER_PORT_MM: tuple[float, float, float] = (-60.0, 150.0, 0.0)
"""Default port of the second PSM (the forceps), tissue coordinates, mm: over the free-edge
side (-x_t), in the tissue plane, 150 mm above the block's bottom; its forceps come down on
the top surface from the free-edge side."""

PORT_LIMIT_MM = 1000.0
"""Largest accepted |component| of a port position (mm)."""


def check_direction(value: Any, source: str | None, dotted: str) -> tuple[float, float, float]:
    """``value`` as 3 finite numbers of non-zero length (a direction, any scale), else an
    InputError naming ``dotted``.

    Args:
        value: the value read, 3 numbers [x_t, y_t, n_t] (tissue axes, any length).
        source: the input's name for the message (None: none).
        dotted: the field's dotted name for the message (``robot.shaft_direction``).

    Returns:
        The 3 components as floats, not normalised.

    Raises:
        InputError: not 3 numbers, a component not finite, or the zero vector.
    """
    if (not isinstance(value, list | tuple) or len(value) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise InputError(source, dotted, f"must be 3 numbers [x_t, y_t, n_t], got {value!r}")
    direction = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in direction):
        raise InputError(source, dotted, f"each component must be finite, got {list(value)!r}")
    if math.hypot(*direction) < 1e-9:
        raise InputError(source, dotted, f"must not be the zero vector, got {list(value)!r}")
    return direction  # type: ignore[return-value]


@dataclass(frozen=True)
class GrasperConfig:
    """Placement of the second arm, which holds the forceps of a counter-traction plan.

    Attributes:
        base_offset_mm: position (x_t, y_t, n_t) of its base frame origin relative to the
            tissue origin, tissue axes, mm (as RobotConfig.base_offset_mm). A base over the
            table's footprint must be on or above the table top (y_t >= 0). Panda only.
        base_yaw_deg: rotation of its base about y_t, degrees (as RobotConfig.base_yaw_deg:
            the base x axis is (sin yaw, 0, cos yaw) in tissue axes). Panda only.
        kind: "panda" or "psm"; None: the needle arm's kind (both arms are of one kind).
        port_mm: PSM only: its port (remote centre of motion), tissue coordinates, mm.
        shaft_direction: PSM only: the shaft's nominal direction (tissue axes, any length);
            None: from the port toward the grasp's jaws on the top surface.
    """

    base_offset_mm: tuple[float, float, float] = setting(
        DEFAULT_GRASPER_BASE_OFFSET_MM, ge=-BASE_OFFSET_LIMIT_MM, le=BASE_OFFSET_LIMIT_MM,
        what="3 numbers [x_t, y_t, n_t] in mm")
    base_yaw_deg: float = setting(DEFAULT_GRASPER_BASE_YAW_DEG, ge=-180.0, le=180.0)
    kind: str | None = setting(None, choices=ARM_KINDS)
    port_mm: tuple[float, float, float] = setting(
        DEFAULT_GRASPER_PORT_MM, ge=-PORT_LIMIT_MM, le=PORT_LIMIT_MM,
        what="3 numbers [x_t, y_t, n_t] in mm")
    shaft_direction: tuple[float, float, float] | None = setting(
        None, ge=-SHAFT_DIRECTION_LIMIT, le=SHAFT_DIRECTION_LIMIT,
        what="3 numbers [x_t, y_t, n_t]")

    def to_dict(self) -> dict[str, Any]:
        """Plain-type dictionary (TOML/JSON friendly); the PSM fields only when set."""
        out: dict[str, Any] = {"base_offset_mm": list(self.base_offset_mm),
                               "base_yaw_deg": self.base_yaw_deg}
        if self.kind is not None:
            out["kind"] = self.kind
        if self.port_mm != DEFAULT_GRASPER_PORT_MM:
            out["port_mm"] = list(self.port_mm)
        if self.shaft_direction is not None:
            out["shaft_direction"] = list(self.shaft_direction)
        return out


@dataclass(frozen=True)
class RobotConfig:
    """Placement of the arm (and of the second arm), stitch speed and grasp.

    The scenario's ``[robot]`` fields are the needle arm's; ``[robot.grasper]`` places the
    second arm, which is built only for a plan with a grasp (counter-traction).

    Attributes:
        base_offset_mm: position (x_t, y_t, n_t) of the arm's base frame origin (link0,
            bottom of the base) relative to the tissue origin (bottom corner of the
            cross-section at the free edge, mid-depth), in tissue axes, mm.
        base_yaw_deg: rotation of the base about the vertical y_t, degrees; 0 means the
            base x axis points along +n_t (into the block, like the driver shaft), positive
            turns it toward +x_t (the base x axis is (sin yaw, 0, cos yaw) in tissue axes).
        step_time_s: duration of one insertion step of the stitch, seconds (a step in which
            the needle turns more than the scenario's step_rad takes proportionally longer).
        arm_file: MJCF of another arm to include instead of models/panda.xml (must keep the
            contract written at the top of panda.xml); None for the default. It must exist
            and be readable when the scenario is loaded.
        grasp_from_swage_rad: angle along the needle arc from the swage end to the point
            where the driver's jaws hold the wire, radians.
        grasper: placement of the second arm (the ``[robot.grasper]`` table).
        kind: "panda" (the Franka Panda, default) or "psm" (the dVRK PSM with the large
            needle driver, stitchsim.robot.psm); base_offset_mm, base_yaw_deg and arm_file
            are the Panda's, port_mm and shaft_direction the PSM's.
        port_mm: the PSM's port (its remote centre of motion) relative to the tissue
            origin, tissue coordinates (x_t, y_t, n_t), mm.
        shaft_direction: the PSM shaft's nominal direction, tissue axes (any length): the
            shaft points along it at outer_yaw = outer_pitch = 0; None: from the port toward
            the bite centre on the top surface.
    """

    base_offset_mm: tuple[float, float, float] = setting(
        DEFAULT_BASE_OFFSET_MM, ge=-BASE_OFFSET_LIMIT_MM, le=BASE_OFFSET_LIMIT_MM,
        what="3 numbers [x_t, y_t, n_t] in mm")
    base_yaw_deg: float = setting(DEFAULT_BASE_YAW_DEG, ge=-180.0, le=180.0)
    step_time_s: float = setting(0.1, gt=0.0, le=STEP_TIME_LIMIT_S)
    arm_file: str | None = setting(None, nonempty=True)
    grasp_from_swage_rad: float = setting(0.35, gt=0.0, le=GRASP_FROM_SWAGE_MAX_RAD)
    grasper: GrasperConfig = field(default_factory=GrasperConfig)
    kind: str = setting("panda", choices=ARM_KINDS)
    port_mm: tuple[float, float, float] = setting(
        DEFAULT_PORT_MM, ge=-PORT_LIMIT_MM, le=PORT_LIMIT_MM,
        what="3 numbers [x_t, y_t, n_t] in mm")
    shaft_direction: tuple[float, float, float] | None = setting(
        None, ge=-SHAFT_DIRECTION_LIMIT, le=SHAFT_DIRECTION_LIMIT,
        what="3 numbers [x_t, y_t, n_t]")

    @property
    def grasper_kind(self) -> str:
        """The second arm's kind: ``grasper.kind``, or the needle arm's when unset."""
        return self.grasper.kind or self.kind

    def to_dict(self) -> dict[str, Any]:
        """Plain-type dictionary (TOML/JSON friendly); arm_file omitted when None, grasper
        when it is the default, the PSM fields for a Panda at their defaults (so that
        results stored before they existed compare equal)."""
        out: dict[str, Any] = {
            "base_offset_mm": list(self.base_offset_mm),
            "base_yaw_deg": self.base_yaw_deg,
            "step_time_s": self.step_time_s,
            "grasp_from_swage_rad": self.grasp_from_swage_rad,
        }
        if self.arm_file is not None:
            out["arm_file"] = self.arm_file
        if self.grasper != GrasperConfig():
            out["grasper"] = self.grasper.to_dict()
        if self.kind != "panda":
            out["kind"] = self.kind
        if self.kind != "panda" or self.port_mm != DEFAULT_PORT_MM:
            out["port_mm"] = list(self.port_mm)
        if self.shaft_direction is not None:
            out["shaft_direction"] = list(self.shaft_direction)
        return out


def check_arm_file(path: str | Path, source: str | None, field: str = "robot.arm_file") -> Path:
    """``path`` if it is a readable file, else an InputError naming ``field``.

    Args:
        path: the arm file's path.
        source: the input's name for the message.
        field: the field's dotted name for the message.

    Returns:
        ``path`` as a ``Path`` (not resolved).

    Raises:
        InputError: no such file, or it cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(source, field, f"no such file: {path}")
    try:
        with path.open("rb") as handle:
            handle.read(1)
    except OSError as exc:
        raise InputError(source, field, f"cannot read {path} ({exc.__class__.__name__})"
                         ) from None
    return path


def check_robot_config(config: RobotConfig, source: str | None) -> None:
    """The field checks of a RobotConfig made in code, and its arm file (exists, readable).

    Args:
        config: the configuration to check (and its ``grasper``).
        source: the input's name for the messages.

    Raises:
        InputError: a field out of range or of the wrong type, a missing or unreadable arm
            file, a zero shaft direction, arms of two kinds, or an arm file with the PSM.
    """
    check_dataclass(config, source, "robot")
    check_dataclass(config.grasper, source, "robot.grasper")
    if config.arm_file is not None:
        check_arm_file(config.arm_file, source)
    for direction, dotted in ((config.shaft_direction, "robot.shaft_direction"),
                              (config.grasper.shaft_direction, "robot.grasper.shaft_direction")):
        if direction is not None:
            check_direction(direction, source, dotted)
    _check_kinds(config, source)


def _check_kinds(config: RobotConfig, source: str | None) -> None:
    """Both arms are of one kind; a PSM takes no arm file."""
    if config.grasper_kind != config.kind:
        raise InputError(source, "robot.grasper.kind",
                         f"{config.grasper_kind!r} beside a {config.kind!r} needle arm: both "
                         "arms must be of one kind")
    if config.kind == "psm" and config.arm_file is not None:
        raise InputError(source, "robot.arm_file",
                         "is a Panda-contract arm; a PSM (kind = \"psm\") takes none")


def robot_config_from_dict(
    d: dict[str, Any], source: str, base_dir: str | Path | None = None
) -> RobotConfig:
    """Validate a ``[robot]`` table and build a RobotConfig (missing keys take defaults).

    Args:
        d: the table as parsed from TOML (or any mapping of plain values).
        source: name of the input, used in messages (e.g. the scenario file path).
        base_dir: directory that a relative ``arm_file`` is relative to; default: the
            directory of ``source`` if that is an existing file, else the working directory.

    Raises:
        InputError: one line ``"<source>: robot.<field>: <what is wrong>"`` (or
            ``robot.grasper.<field>`` for the ``[robot.grasper]`` sub-table) for an unknown
            key, a value of the wrong type or out of range, or an arm file that does not
            exist or cannot be read.
    """

    def arm_file(value: Any, dotted: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise InputError(source, dotted, f"must be a non-empty path string, got {value!r}")
        path = Path(value)
        if not path.is_absolute():
            folder = base_dir
            if folder is None:
                source_path = Path(source)
                folder = source_path.parent if source_path.is_file() else Path.cwd()
            path = Path(folder) / path
        return str(check_arm_file(path, source, dotted).resolve())

    def direction(value: Any, dotted: str) -> tuple[float, float, float]:
        return check_direction(value, source, dotted)

    def grasper(value: Any, dotted: str) -> GrasperConfig:
        return read_dataclass(GrasperConfig, value, source, dotted,
                              convert={"shaft_direction": direction})

    config = read_dataclass(RobotConfig, d, source, "robot",
                            convert={"arm_file": arm_file, "grasper": grasper,
                                     "shaft_direction": direction})
    _check_kinds(config, source)
    return config


def with_arm_kind(config: RobotConfig | None, kind: str) -> RobotConfig:
    """``config`` (None: RobotConfig()) with both arms of ``kind`` ("panda" or "psm"), as the
    command line's ``--robot`` asks: the grasper follows the needle arm, and a Panda arm file
    is dropped for the PSM.

    Args:
        config: the configuration (None: ``RobotConfig()``).
        kind: "panda" or "psm".

    Returns:
        A copy with ``kind`` set, ``grasper.kind`` unset and, for the PSM, no arm file.

    Raises:
        InputError: ``kind`` is not one of ARM_KINDS (naming ``--robot``).
    """
    import dataclasses

    if kind not in ARM_KINDS:
        raise InputError(None, "--robot", f"must be one of {', '.join(ARM_KINDS)}, got {kind!r}")
    config = config or RobotConfig()
    return dataclasses.replace(
        config, kind=kind, arm_file=None if kind == "psm" else config.arm_file,
        grasper=dataclasses.replace(config.grasper, kind=None))


def check_ports(config: RobotConfig, block_mm: tuple[float, float, float],
                source: str | None) -> None:
    """A PSM's ports (the needle arm's and the forceps arm's) must lie above the table top
    (y_t > 0) and outside the tissue block [0, W] x [0, H] x [-t/2, t/2] (mm, tissue
    coordinates); InputError naming the field otherwise. Nothing to check for the Panda.

    Args:
        config: the robot configuration (its ``port_mm`` and ``grasper.port_mm``).
        block_mm: (W, H, t) of the tissue block, mm.
        source: the input's name for the messages.

    Raises:
        InputError: a port at or below the table top or inside the block.
    """
    if config.kind != "psm":
        return
    width, height, thickness = block_mm
    for port, dotted in ((config.port_mm, "robot.port_mm"),
                         (config.grasper.port_mm, "robot.grasper.port_mm")):
        x_t, y_t, n_t = port
        if y_t <= 0.0:
            raise InputError(source, dotted, f"the port {list(port)} mm must be above the "
                             "table top (y_t > 0)")
        if 0.0 <= x_t <= width and y_t <= height and abs(n_t) <= 0.5 * thickness:
            raise InputError(source, dotted, f"the port {list(port)} mm is inside the tissue "
                             f"block ({width:g} x {height:g} x {thickness:g} mm)")
