"""Independent reference: the same hyperelastic plane-strain problem (SVK or neo-Hookean)
with scikit-fem P2 triangles.

Test-only. Total-Lagrangian Newton with load stepping on a structured triangle
mesh; the RKPM answers are checked against it.
"""

from __future__ import annotations

import numpy as np
from skfem import (
    Basis,
    BilinearForm,
    ElementTriP2,
    ElementVector,
    FacetBasis,
    LinearForm,
    MeshTri,
    asm,
    condense,
    solve,
)
from skfem.helpers import ddot, det, eye, grad, inv, mul, trace, transpose


def hyperelastic_fem(width, height, lam, mu, tractions, clamp="right", spacing=1.25,
                     load_steps=10, tol=1e-10, material="svk"):
    """Solve and return a function u(points (n, 2)) -> (n, 2).

    tractions: list of (edge, interval or None, (tx, ty)) dead loads in MPa.
    material: "svk" (S = lam tr(E) I + 2 mu E) or "neo-hookean"
    (P = mu (F - F^-T) + lam ln(J) F^-T).
    """
    nx, ny = round(width / spacing) + 1, round(height / spacing) + 1
    mesh = MeshTri.init_tensor(np.linspace(0, width, nx), np.linspace(0, height, ny))
    element = ElementVector(ElementTriP2())
    basis = Basis(mesh, element, intorder=4)

    def deformation_gradient(w):
        return grad(w["u"]) + eye(np.ones_like(w["u"].grad[0, 0]), 2)

    def kinematics(w):
        F = deformation_gradient(w)
        E = 0.5 * (mul(transpose(F), F) - eye(np.ones_like(F[0, 0]), 2))
        S = lam * eye(trace(E), 2) + 2 * mu * E
        return F, S

    def neo_hookean(w):
        F = deformation_gradient(w)
        FinvT = transpose(inv(F))
        log_J = np.log(det(F))
        return F, FinvT, log_J

    @LinearForm
    def internal(v, w):
        if material == "neo-hookean":
            F, FinvT, log_J = neo_hookean(w)
            return ddot(mu * (F - FinvT) + lam * log_J * FinvT, grad(v))
        F, S = kinematics(w)
        return ddot(mul(F, S), grad(v))

    @BilinearForm
    def tangent(du, v, w):
        dF = grad(du)
        if material == "neo-hookean":
            F, FinvT, log_J = neo_hookean(w)
            dP = (mu * dF + (mu - lam * log_J) * mul(FinvT, mul(transpose(dF), FinvT))
                  + lam * trace(mul(transpose(FinvT), dF)) * FinvT)
            return ddot(dP, grad(v))
        F, S = kinematics(w)
        dE = 0.5 * (mul(transpose(dF), F) + mul(transpose(F), dF))
        dS = lam * eye(trace(dE), 2) + 2 * mu * dE
        return ddot(mul(dF, S) + mul(F, dS), grad(v))

    coord = {"left": (0, 0.0), "right": (0, width), "bottom": (1, 0.0), "top": (1, height)}
    f_ext = np.zeros(basis.N)
    for edge, interval, value in tractions:
        axis, bound = coord[edge]
        other = 1 - axis
        lo, hi = interval if interval is not None else (0.0, (height if axis == 0 else width))

        def on_edge(x, axis=axis, bound=bound, other=other, lo=lo, hi=hi):
            return np.isclose(x[axis], bound) & (x[other] >= lo - 1e-9) & (x[other] <= hi + 1e-9)

        facets = mesh.facets_satisfying(on_edge)
        fbasis = FacetBasis(mesh, element, facets=facets, intorder=4)
        t = np.asarray(value, dtype=float)

        @LinearForm
        def load(v, w, t=t):
            return t[0] * v[0] + t[1] * v[1]

        f_ext += asm(load, fbasis)
    axis, bound = coord[clamp]
    fixed = basis.get_dofs(lambda x: np.isclose(x[axis], bound)).all()
    x = np.zeros(basis.N)
    for s in np.linspace(1.0 / load_steps, 1.0, load_steps):
        for _ in range(30):
            uh = basis.interpolate(x)
            r = asm(internal, basis, u=uh) - s * f_ext
            r[fixed] = 0.0
            if np.linalg.norm(r) < tol * max(1.0, np.linalg.norm(s * f_ext)):
                break
            K = asm(tangent, basis, u=uh)
            x = x + solve(*condense(K, -r, D=fixed))
        else:
            raise RuntimeError(f"FEM reference did not converge at load factor {s}")
    probes = basis.probes

    def displacement(points):
        points = np.asarray(points, dtype=float)
        P = probes(points.T)
        out = P @ x
        return out.reshape(2, -1).T if out.size == 2 * len(points) else out

    # ElementVector DOFs interleave components; probes returns [u_x..., u_y...] stacked
    return displacement
