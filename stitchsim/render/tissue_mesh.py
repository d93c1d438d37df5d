"""The deformed tissue block as one MuJoCo mesh whose vertices follow the RKPM field.

Geometry. The 2D model is plane strain: the displacement is the same through the whole
thickness, so the deformed block is the deformed cross-section extruded along n_t. The
renderer draws the half of it behind the needle plane, n_t in [-T/2, 0] (a cut-away at the
needle's plane: the cameras look from the +n_t side, so the cut face, where the needle
turns, faces them):

* the cut face n_t = 0 and the back face n_t = -T/2: the same reference grid X_ij of the
  cross-section, drawn at x = X + K u(X) (K = magnify), two triangles per grid cell;
* the four sides: the grid's boundary polyline extruded between the two faces;
* material grid lines on the cut face (every GRID_LINE_SPACING_MM around the bite): thin
  ribbons just in front of it along grid lines of the reference grid, so they deform
  with the tissue and show the strain.

Colour. Every vertex carries the texture coordinate u = |u(X)| / u_max (true-scale mm, not
magnified) into a viridis texture, so OpenGL interpolates the colour over the triangles;
the grid lines use the darkened half of the same texture.

Per frame the vertex positions, normals and texture coordinates are written into the
model's mesh arrays (in the geom's local frame: MuJoCo re-centres meshes when it compiles)
and ``mjr_uploadMesh`` sends them to the GPU. The static ``tissue`` box geom is hidden
(moved to a geom group the renderer does not show).

Grid. A tensor-product grid, FINE_SPACING_MM apart within R + FINE_MARGIN_MM of the bite
centre (x) and of the top surface (y), where the needle deforms the tissue most, and
COARSE_SPACING_MM elsewhere; grid lines lie on grid coordinates of the fine region.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.render.colormap import (
    LINE_V,
    SURFACE_V,
    TEXTURE_ROWS,
    TEXTURE_WIDTH,
    texture_coordinate,
    texture_rgb,
)
from stitchsim.robot.frames import TissueFrame

MESH_NAME = "render_tissue"
TEXTURE_NAME = "render_tissue_colours"
MATERIAL_NAME = "render_tissue_material"
STATIC_TISSUE_GEOM = "tissue"
HIDDEN_GEOM_GROUP = 5
"""Geom group that the renderer switches off (the static tissue box goes there)."""

FINE_SPACING_MM = 0.5
COARSE_SPACING_MM = 2.5
GRID_LINE_SPACING_MM = 2.5
FINE_MARGIN_MM = 5.0
LINE_WIDTH_MM = 0.14
LINE_OFFSET_MM = 0.03
"""Grid-line ribbons lie this far in front of the cut face (no depth fighting)."""


def _axis(length: float, origin: float, reach: float, fine: float, coarse: float,
          line: float) -> tuple[NDArray[np.float64], NDArray[np.bool_], tuple[float, float]]:
    """Grid coordinates on [0, length], which of them carry a grid line, and the fine range.

    ``fine`` apart within ``reach`` (rounded up to whole line spacings) of ``origin``,
    ``coarse`` apart (counted from origin) elsewhere, both ends included; lines at
    origin + k * line inside the fine range, not on the block's edges. No two coordinates
    are closer than fine / 2."""
    half = np.ceil(reach / line) * line
    lo, hi = max(0.0, origin - half), min(length, origin + half)
    k_fine = np.arange(np.ceil((lo - origin) / fine - 1e-9),
                       np.floor((hi - origin) / fine + 1e-9) + 1)
    fine_pts = origin + fine * k_fine
    k_coarse = np.arange(np.floor(-origin / coarse), np.ceil((length - origin) / coarse) + 1)
    coarse_pts = origin + coarse * k_coarse
    coarse_pts = coarse_pts[((coarse_pts < lo - fine / 2) | (coarse_pts > hi + fine / 2))
                            & (coarse_pts > fine / 2) & (coarse_pts < length - fine / 2)]
    ends = np.array([0.0, length])
    ends = ends[np.min(np.abs(ends[:, None] - fine_pts[None, :]), axis=1) > fine / 2]
    coords = np.unique(np.concatenate([fine_pts, coarse_pts, ends]))
    steps = (coords - origin) / line
    on_line = ((coords >= lo - 1e-9) & (coords <= hi + 1e-9) & (coords > 1e-9)
               & (coords < length - 1e-9) & (np.abs(steps - np.round(steps)) < 1e-6))
    return coords, on_line, (float(lo), float(hi))


@dataclass(frozen=True)
class TissueGrid:
    """Reference grid of the cross-section: vertex (i, j) = (x_mm[i], y_mm[j]), index
    i * ny + j; ``x_line``/``y_line`` mark coordinates that carry a material grid line,
    ``x_fine``/``y_fine`` the fine ranges (mm) that the lines span.

    Attributes:
        x_mm: (nx,) float, increasing reference x_t, mm.
        y_mm: (ny,) float, increasing reference y_t, mm.
        x_line: (nx,) bool, the x_mm that carry a vertical grid line.
        y_line: (ny,) bool, the y_mm that carry a horizontal grid line.
        x_fine: (low, high) of the fine range along x_t, mm.
        y_fine: (low, high) of the fine range along y_t, mm.
    """

    x_mm: NDArray[np.float64]
    y_mm: NDArray[np.float64]
    x_line: NDArray[np.bool_]
    y_line: NDArray[np.bool_]
    x_fine: tuple[float, float]
    y_fine: tuple[float, float]

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.x_mm), len(self.y_mm)

    @property
    def points_mm(self) -> NDArray[np.float64]:
        """(nx * ny, 2) reference points, mm."""
        X, Y = np.meshgrid(self.x_mm, self.y_mm, indexing="ij")
        return np.column_stack([X.ravel(), Y.ravel()])

    def lines(self) -> list[NDArray[np.int64]]:
        """Grid indices along each material grid line (vertical lines, then horizontal),
        within the fine region.

        Returns:
            One (k,) int array of grid indices (i * ny + j) per line, k >= 2.
        """
        nx, ny = self.shape
        idx = np.arange(nx * ny).reshape(nx, ny)
        x_in = np.flatnonzero((self.x_mm >= self.x_fine[0] - 1e-9)
                              & (self.x_mm <= self.x_fine[1] + 1e-9))
        y_in = np.flatnonzero((self.y_mm >= self.y_fine[0] - 1e-9)
                              & (self.y_mm <= self.y_fine[1] + 1e-9))
        vertical = [idx[i, y_in] for i in np.flatnonzero(self.x_line)]
        horizontal = [idx[x_in, j] for j in np.flatnonzero(self.y_line)]
        return [line for line in vertical + horizontal if len(line) >= 2]


def tissue_grid(scenario, fine_mm: float = FINE_SPACING_MM, coarse_mm: float = COARSE_SPACING_MM,
                line_mm: float = GRID_LINE_SPACING_MM) -> TissueGrid:
    """The render grid of a scenario's cross-section (refined around the bite).

    Args:
        scenario: the scenario (its tissue size, needle radius R and bite centre).
        fine_mm: the spacing within R + FINE_MARGIN_MM of the bite centre and of the top
            surface, mm.
        coarse_mm: the spacing elsewhere, mm.
        line_mm: the spacing of the material grid lines, mm.

    Returns:
        The ``TissueGrid``.
    """
    t, r, cx = scenario.tissue, scenario.needle.radius_mm, scenario.bite.centre_x_mm
    reach = r + FINE_MARGIN_MM
    x, x_line, x_fine = _axis(t.width_mm, cx, reach, fine_mm, coarse_mm, line_mm)
    y, y_line, y_fine = _axis(t.height_mm, t.height_mm, reach, fine_mm, coarse_mm, line_mm)
    return TissueGrid(x, y, x_line, y_line, x_fine, y_fine)


def _boundary_loop(nx: int, ny: int) -> list[NDArray[np.int64]]:
    """Grid indices of the four sides, counter-clockwise in (x_t, y_t): bottom, right,
    top, left; consecutive sides share their corner."""
    idx = np.arange(nx * ny).reshape(nx, ny)
    return [idx[:, 0], idx[-1, :], idx[::-1, -1], idx[0, ::-1]]


def _polyline_normals(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """In-plane unit normals (n, 2) of a polyline (n, 2): its tangent turned by -90 deg."""
    tangent = np.gradient(points, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    return np.column_stack([tangent[:, 1], -tangent[:, 0]])


class TissueMesh:
    """Topology, spec elements and per-frame update of the deformed tissue mesh.

    Vertex layout: the cut face's grid (ng), the back face's grid (ng), then two vertices
    (either side) per point of every grid line.

    Args:
        grid: the reference grid.
        thickness_mm: block depth T; the mesh spans n_t in [-T/2, 0].
    """

    def __init__(self, grid: TissueGrid, thickness_mm: float) -> None:
        self.grid = grid
        self.thickness_mm = float(thickness_mm)
        nx, ny = grid.shape
        ng = nx * ny
        self.n_grid = ng
        idx = np.arange(ng).reshape(nx, ny)
        a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
        c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        cut = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])  # +n_t
        back = cut[:, ::-1] + ng  # -n_t
        self.sides = _boundary_loop(nx, ny)
        faces, face_normals = [cut, back], [np.zeros_like(cut), np.ones_like(back)]
        normal_base = 2  # normals 0 (+n_t) and 1 (-n_t) are the faces'
        for side in self.sides:
            p, q = side[:-1], side[1:]
            k = np.arange(len(side) - 1) + normal_base
            # outward for a counter-clockwise loop: (cut p, back q, cut q), (cut p, back p, back q)
            faces += [np.column_stack([p, q + ng, q]), np.column_stack([p, p + ng, q + ng])]
            face_normals += [np.column_stack([k, k + 1, k + 1]), np.column_stack([k, k, k + 1])]
            normal_base += len(side)
        self.lines = grid.lines()
        self.line_points = (np.concatenate(self.lines) if self.lines
                            else np.zeros(0, dtype=np.int64))
        base = 2 * ng
        for line in self.lines:
            m = np.arange(len(line) - 1)
            left, right = base + 2 * m, base + 2 * m + 1  # the two sides of point m
            faces += [np.column_stack([left, right, right + 2]),
                      np.column_stack([left, right + 2, left + 2])]
            face_normals += [np.zeros((2 * len(m), 3), dtype=np.int64)]
            base += 2 * len(line)
        self.faces = np.vstack(faces).astype(np.int32)
        self.face_normals = np.vstack(face_normals).astype(np.int32)
        self.n_normals = normal_base
        self.n_vertices = base
        self._fix_ribbon_winding()
        self._model_slots: tuple[int, int, int, int] | None = None
        self._geom_pose: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self.mesh_id = -1

    def _fix_ribbon_winding(self) -> None:
        """Orient every ribbon triangle toward +n_t (as the cut face), in the reference."""
        vertices = self.vertices_mm(self.grid.points_mm)
        ribbon = np.flatnonzero(self.faces.min(axis=1) >= 2 * self.n_grid)
        tri = vertices[self.faces[ribbon]]
        normal_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
        flip = ribbon[normal_n < 0]
        self.faces[flip] = self.faces[flip][:, ::-1]

    # ------------------------------------------------------------ geometry
    def vertices_mm(self, deformed_mm: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n_vertices, 3) tissue coordinates (x_t, y_t, n_t) mm for the deformed grid.

        Args:
            deformed_mm: (ng, 2) float, the grid's points at X + K u(X), tissue plane, mm.

        Returns:
            (n_vertices, 3) float, tissue coordinates, mm.
        """
        ng = self.n_grid
        out = np.empty((self.n_vertices, 3))
        out[:ng, :2] = deformed_mm
        out[ng:2 * ng, :2] = deformed_mm
        out[:ng, 2] = 0.0
        out[ng:2 * ng, 2] = -0.5 * self.thickness_mm
        if len(self.line_points):
            ribbon = out[2 * ng:].reshape(-1, 2, 3)
            centre = deformed_mm[self.line_points]
            normal = np.vstack([_polyline_normals(deformed_mm[line]) for line in self.lines])
            half = 0.5 * LINE_WIDTH_MM * normal
            ribbon[:, 0, :2] = centre + half
            ribbon[:, 1, :2] = centre - half
            ribbon[:, :, 2] = LINE_OFFSET_MM
        return out

    def normals_tissue(self, deformed_mm: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n_normals, 3) unit normals in tissue axes: the faces', then each side's
        outward in-plane normals at its vertices (from the deformed boundary).

        Args:
            deformed_mm: (ng, 2) float, the deformed grid, tissue plane, mm.

        Returns:
            (n_normals, 3) float, tissue axes (x_t, y_t, n_t).
        """
        normals = [np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])]
        for side in self.sides:
            normals.append(np.column_stack([_polyline_normals(deformed_mm[side]),
                                            np.zeros(len(side))]))
        return np.vstack(normals)

    def texcoords(self, colour_values: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n_vertices, 2) texture coordinates from the grid's colour values (ng,) in [0, 1]:
        the surface rows of the texture for the block, the grid-line rows for the lines.

        Args:
            colour_values: (ng,) float, |u| / u_max at the grid's points, in [0, 1].

        Returns:
            (n_vertices, 2) float, texture (u, v).
        """
        ng = self.n_grid
        u = texture_coordinate(colour_values)
        out = np.empty((self.n_vertices, 2))
        out[:ng, 0] = u
        out[ng:2 * ng, 0] = u
        out[:2 * ng, 1] = SURFACE_V
        out[2 * ng:, 0] = np.repeat(u[self.line_points], 2)
        out[2 * ng:, 1] = LINE_V
        return out

    # ------------------------------------------------------------- the spec
    def add_to_spec(self, spec: mujoco.MjSpec, frame: TissueFrame) -> None:
        """Add the texture, material, mesh and geom (in the world body, undeformed) and
        hide the static tissue box.

        Args:
            spec: the scene's spec before it is compiled.
            frame: the tissue frame (mm -> world m).
        """
        texture = spec.add_texture(name=TEXTURE_NAME, type=mujoco.mjtTexture.mjTEXTURE_2D,
                                   width=TEXTURE_WIDTH, height=TEXTURE_ROWS, nchannel=3)
        texture.data = texture_rgb()
        material = spec.add_material(name=MATERIAL_NAME, rgba=[1.0, 1.0, 1.0, 1.0],
                                     emission=0.35, specular=0.15, shininess=0.3)
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = TEXTURE_NAME
        reference = self.grid.points_mm
        world = frame.points3_to_world(self.vertices_mm(reference))
        normals = self.normals_tissue(reference) @ frame.world_R_tissue.T
        mesh = spec.add_mesh(name=MESH_NAME)
        mesh.uservert = world.ravel().tolist()
        mesh.usernormal = normals.ravel().tolist()
        mesh.userface = self.faces.ravel().tolist()
        mesh.userfacenormal = self.face_normals.ravel().tolist()
        mesh.usertexcoord = self.texcoords(np.zeros(self.n_grid)).ravel().tolist()
        mesh.userfacetexcoord = self.faces.ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        spec.worldbody.add_geom(name=MESH_NAME, type=mujoco.mjtGeom.mjGEOM_MESH,
                                meshname=MESH_NAME, material=MATERIAL_NAME, contype=0,
                                conaffinity=0, group=0, density=0.0)
        spec.geom(STATIC_TISSUE_GEOM).group = HIDDEN_GEOM_GROUP

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Find the mesh in the compiled model and check that the compiler kept its layout;
        ``data`` must have current kinematics (the geom is static).

        Args:
            model: the compiled model with the mesh of ``add_to_spec``.
            data: its data, with current kinematics.

        Raises:
            RuntimeError: the compiler changed the mesh's counts or reordered its faces.
        """
        mesh_id = model.mesh(MESH_NAME).id
        geom_id = model.geom(MESH_NAME).id
        counts = (int(model.mesh_vertnum[mesh_id]), int(model.mesh_normalnum[mesh_id]),
                  int(model.mesh_texcoordnum[mesh_id]), int(model.mesh_facenum[mesh_id]))
        expected = (self.n_vertices, self.n_normals, self.n_vertices, len(self.faces))
        if counts != expected:
            raise RuntimeError(f"the compiled tissue mesh has (vertices, normals, texcoords, "
                               f"faces) = {counts}, expected {expected}")
        first = int(model.mesh_faceadr[mesh_id])
        if not np.array_equal(model.mesh_face[first:first + len(self.faces)], self.faces):
            raise RuntimeError("the compiler reordered the tissue mesh's faces")
        self.mesh_id = mesh_id
        self._model_slots = (int(model.mesh_vertadr[mesh_id]), int(model.mesh_normaladr[mesh_id]),
                             int(model.mesh_texcoordadr[mesh_id]), geom_id)
        self._geom_pose = (data.geom_xpos[geom_id].copy(),
                           data.geom_xmat[geom_id].reshape(3, 3).copy())

    def update(self, model: mujoco.MjModel, frame: TissueFrame, deformed_mm: NDArray[np.float64],
               colour_values: NDArray[np.float64]) -> None:
        """Write the deformed grid (ng, 2) mm and its colour values (ng,) in [0, 1] into the
        model's mesh arrays (call ``mjr_uploadMesh`` afterwards).

        Args:
            model: the bound model; its mesh vertex, normal and texture arrays change.
            frame: the tissue frame (mm -> world m).
            deformed_mm: (ng, 2) float, the deformed grid, tissue plane, mm.
            colour_values: (ng,) float, in [0, 1].

        Raises:
            RuntimeError: ``bind`` was not called first.
        """
        if self._model_slots is None or self._geom_pose is None:
            raise RuntimeError("TissueMesh.bind must be called first")
        vert_adr, normal_adr, tex_adr, _ = self._model_slots
        position, rotation = self._geom_pose
        world = frame.points3_to_world(self.vertices_mm(deformed_mm))
        model.mesh_vert[vert_adr:vert_adr + self.n_vertices] = (world - position) @ rotation
        normals = self.normals_tissue(deformed_mm) @ frame.world_R_tissue.T
        model.mesh_normal[normal_adr:normal_adr + self.n_normals] = normals @ rotation
        model.mesh_texcoord[tex_adr:tex_adr + self.n_vertices] = self.texcoords(colour_values)
