"""Hyperelastic laws, plane strain, total Lagrangian: Saint Venant-Kirchhoff (the paper's)
and compressible neo-Hookean (``NeoHookean``, below); ``MATERIALS`` maps the scenario's
``tissue.material`` names to them.

Saint Venant-Kirchhoff: with F = I + grad_X u (2x2 in plane strain, F_33 = 1) and
E = (F^T F - I) / 2:

    W(E) = lam / 2 (tr E)^2 + mu E:E           strain energy density (N mm / mm^3 = MPa)
    S    = lam tr(E) I + 2 mu E                2nd Piola-Kirchhoff stress (MPa)
    P    = F S                                 1st Piola-Kirchhoff stress (MPa)

and the first elasticity tensor (the consistent tangent, material + geometric):

    A_iJkL = dP_iJ / dF_kL = delta_ik S_JL + lam F_iJ F_kL + mu (F F^T)_ik delta_JL + mu F_iL F_kJ.

A has the major symmetry A_iJkL = A_kLiJ, so the stiffness matrix is symmetric.
All functions are vectorised over a leading axis of integration points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def _components(grad_u: NDArray[np.float64]) -> list[list[NDArray[np.float64]]]:
    """F = I + grad u as its four (n,) components, f[i][J]."""
    return [[grad_u[:, 0, 0] + 1.0, grad_u[:, 0, 1]], [grad_u[:, 1, 0], grad_u[:, 1, 1] + 1.0]]


def _tensor(c: list[list[NDArray[np.float64]]]) -> NDArray[np.float64]:
    """(n, 2, 2) from the four (n,) components c[i][j]."""
    out = np.empty((len(c[0][0]), 2, 2))
    for i in range(2):
        for j in range(2):
            out[:, i, j] = c[i][j]
    return out


@dataclass(frozen=True)
class SaintVenantKirchhoff:
    """The Saint Venant-Kirchhoff law of the module docstring.

    Attributes:
        lam: Lamé parameter lambda, MPa (N/mm^2).
        mu: Lamé parameter mu (shear modulus), MPa.
    """

    lam: float
    mu: float

    def stress(self, grad_u: NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deformation gradient and stresses.

        Args:
            grad_u: (n, 2, 2) float displacement gradients, grad_u[n, i, J] = du_i/dX_J,
                dimensionless.

        Returns:
            (F, S, P): (n, 2, 2) float each; F dimensionless, S and P in MPa.
        """
        F = grad_u + np.eye(2)
        E = 0.5 * (np.einsum("nki,nkj->nij", F, F) - np.eye(2))
        trE = E[:, 0, 0] + E[:, 1, 1]
        S = 2.0 * self.mu * E
        S[:, 0, 0] += self.lam * trE
        S[:, 1, 1] += self.lam * trE
        P = np.einsum("nik,nkj->nij", F, S)
        return F, S, P

    def energy_density(self, grad_u: NDArray[np.float64]) -> NDArray[np.float64]:
        """W per integration point.

        Args:
            grad_u: (n, 2, 2) float displacement gradients, dimensionless.

        Returns:
            (n,) float, MPa = N mm / mm^3.
        """
        F = grad_u + np.eye(2)
        E = 0.5 * (np.einsum("nki,nkj->nij", F, F) - np.eye(2))
        trE = E[:, 0, 0] + E[:, 1, 1]
        return 0.5 * self.lam * trE**2 + self.mu * np.einsum("nij,nij->n", E, E)

    def evaluate(self, grad_u: NDArray[np.float64], tangent: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """``stress``, ``energy_density`` and ``tangent`` at once, from the components of
        F (each (n,)), the same formulas written out entry by entry. Faster than the three
        calls (no 5-index einsum; E computed once); equal to them to round-off.

        Args:
            grad_u: (n, 2, 2) float displacement gradients, dimensionless.
            tangent: also A.

        Returns:
            (F, S, P, W, A): F, S, P (n, 2, 2) float (F dimensionless, S and P MPa), W (n,)
            float MPa, A (n, 2, 2, 2, 2) float MPa, A[n, i, J, k, L] (None without
            ``tangent``).
        """
        n = len(grad_u)
        f = _components(grad_u)
        # E = (F^T F - I) / 2
        e00 = 0.5 * (f[0][0] * f[0][0] + f[1][0] * f[1][0] - 1.0)
        e01 = 0.5 * (f[0][0] * f[0][1] + f[1][0] * f[1][1])
        e11 = 0.5 * (f[0][1] * f[0][1] + f[1][1] * f[1][1] - 1.0)
        tr = e00 + e11
        s = [[2.0 * self.mu * e00 + self.lam * tr, 2.0 * self.mu * e01],
             [2.0 * self.mu * e01, 2.0 * self.mu * e11 + self.lam * tr]]
        F, S = _tensor(f), _tensor(s)
        P = _tensor([[f[i][0] * s[0][j] + f[i][1] * s[1][j] for j in range(2)] for i in range(2)])
        W = 0.5 * self.lam * tr**2 + self.mu * (e00 * e00 + 2.0 * e01 * e01 + e11 * e11)
        if not tangent:
            return F, S, P, W, None
        # A_iJkL = delta_ik S_JL + lam F_iJ F_kL + mu (F F^T)_ik delta_JL + mu F_iL F_kJ
        fft = [[f[i][0] * f[k][0] + f[i][1] * f[k][1] for k in range(2)] for i in range(2)]
        A = np.empty((n, 2, 2, 2, 2))
        for i in range(2):
            for J in range(2):
                for k in range(2):
                    for L in range(2):
                        a = self.lam * (f[i][J] * f[k][L]) + self.mu * (f[i][L] * f[k][J])
                        if i == k:
                            a += s[J][L]
                        if J == L:
                            a += self.mu * fft[i][k]
                        A[:, i, J, k, L] = a
        return F, S, P, W, A

    def tangent(self, F: NDArray[np.float64], S: NDArray[np.float64]) -> NDArray[np.float64]:
        """First elasticity tensor from F and S of ``stress``.

        Args:
            F: (n, 2, 2) float, dimensionless.
            S: (n, 2, 2) float, MPa.

        Returns:
            (n, 2, 2, 2, 2) float A[n, i, J, k, L], MPa.
        """
        eye = np.eye(2)
        FFt = np.einsum("niM,nkM->nik", F, F)
        A = np.einsum("ik,nJL->niJkL", eye, S)
        A += self.lam * np.einsum("niJ,nkL->niJkL", F, F)
        A += self.mu * np.einsum("nik,JL->niJkL", FFt, eye)
        A += self.mu * np.einsum("niL,nkJ->niJkL", F, F)
        return A


@dataclass(frozen=True)
class NeoHookean:
    """Compressible neo-Hookean hyperelasticity, plane strain, total Lagrangian.

    With C = F^T F (C_33 = 1), J = det F and the same Lamé parameters lam, mu (MPa):

        W = mu / 2 (tr C - 3) - mu ln J + lam / 2 (ln J)^2
        S = mu (I - C^-1) + lam ln(J) C^-1,        P = F S
        A_iJkL = mu delta_ik delta_JL + lam (F^-T)_iJ (F^-T)_kL
                 + (mu - lam ln J) (F^-T)_iL (F^-T)_kJ

    It agrees with SVK to first order (same small-strain moduli) but its energy grows
    without bound as J -> 0: it stiffens under compression where SVK softens and loses
    ellipticity (SVK's uniaxial stress falls to zero at a stretch of 1/sqrt(3)).
    Admissible only for J > 0 (the solver's line search rejects inverted states).

    Attributes:
        lam: Lamé parameter lambda, MPa.
        mu: Lamé parameter mu (shear modulus), MPa.
    """

    lam: float
    mu: float

    @staticmethod
    def _invariants(grad_u: NDArray[np.float64]):
        F = grad_u + np.eye(2)
        J = F[:, 0, 0] * F[:, 1, 1] - F[:, 0, 1] * F[:, 1, 0]
        # F^-T for 2x2: cofactor / det
        FinvT = np.empty_like(F)
        FinvT[:, 0, 0] = F[:, 1, 1]
        FinvT[:, 0, 1] = -F[:, 1, 0]
        FinvT[:, 1, 0] = -F[:, 0, 1]
        FinvT[:, 1, 1] = F[:, 0, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            FinvT /= J[:, None, None]
            logJ = np.log(np.where(J > 0, J, np.nan))
        return F, J, FinvT, logJ

    def stress(self, grad_u: NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deformation gradient and stresses.

        Args:
            grad_u: (n, 2, 2) float displacement gradients, dimensionless.

        Returns:
            (F, S, P): (n, 2, 2) float each; F dimensionless, S and P in MPa (NaN where
            det F <= 0).
        """
        F, _, FinvT, logJ = self._invariants(grad_u)
        P = self.mu * (F - FinvT) + (self.lam * logJ)[:, None, None] * FinvT
        Finv = np.transpose(FinvT, (0, 2, 1))
        S = np.einsum("nIi,niJ->nIJ", Finv, P)
        return F, S, P

    def energy_density(self, grad_u: NDArray[np.float64]) -> NDArray[np.float64]:
        """W per integration point.

        Args:
            grad_u: (n, 2, 2) float displacement gradients, dimensionless.

        Returns:
            (n,) float, MPa; +inf where det F <= 0.
        """
        F, J, _, logJ = self._invariants(grad_u)
        trC = np.einsum("nij,nij->n", F, F) + 1.0
        W = 0.5 * self.mu * (trC - 3.0) - self.mu * logJ + 0.5 * self.lam * logJ**2
        return np.where(J > 0, W, np.inf)

    def tangent(self, F: NDArray[np.float64], S: NDArray[np.float64]) -> NDArray[np.float64]:
        """First elasticity tensor from F of ``stress``.

        Args:
            F: (n, 2, 2) float, dimensionless.
            S: unused (the signature of ``SaintVenantKirchhoff.tangent``).

        Returns:
            (n, 2, 2, 2, 2) float A[n, i, J, k, L], MPa.
        """
        _, _, FinvT, logJ = self._invariants(F - np.eye(2))
        eye = np.eye(2)
        A = self.lam * np.einsum("niJ,nkL->niJkL", FinvT, FinvT)
        A += self.mu * np.einsum("ik,JL->iJkL", eye, eye)
        A += (self.mu - self.lam * logJ)[:, None, None, None, None] * np.einsum(
            "niL,nkJ->niJkL", FinvT, FinvT)
        return A

    def evaluate(self, grad_u: NDArray[np.float64], tangent: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """``stress``, ``energy_density`` and ``tangent`` at once, entry by entry from the
        components of F (as ``SaintVenantKirchhoff.evaluate``); equal to them to round-off.

        Args:
            grad_u: (n, 2, 2) float displacement gradients, dimensionless.
            tangent: also A.

        Returns:
            (F, S, P, W, A) as ``SaintVenantKirchhoff.evaluate`` (A None without
            ``tangent``; S and P NaN and W +inf where det F <= 0).
        """
        n = len(grad_u)
        f = _components(grad_u)
        J = f[0][0] * f[1][1] - f[0][1] * f[1][0]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_J = 1.0 / J
            log_J = np.log(np.where(J > 0, J, np.nan))
        g = [[f[1][1] * inv_J, -f[1][0] * inv_J], [-f[0][1] * inv_J, f[0][0] * inv_J]]  # F^-T
        c = self.lam * log_J
        p = [[self.mu * (f[i][j] - g[i][j]) + c * g[i][j] for j in range(2)] for i in range(2)]
        F, P = _tensor(f), _tensor(p)
        S = _tensor([[g[0][i] * p[0][j] + g[1][i] * p[1][j] for j in range(2)]
                     for i in range(2)])  # S = F^-1 P
        tr_C = f[0][0] ** 2 + f[0][1] ** 2 + f[1][0] ** 2 + f[1][1] ** 2 + 1.0
        W = np.where(J > 0, 0.5 * self.mu * (tr_C - 3.0) - self.mu * log_J
                     + 0.5 * self.lam * log_J**2, np.inf)
        if not tangent:
            return F, S, P, W, None
        # A_iJkL = mu delta_ik delta_JL + lam g_iJ g_kL + (mu - lam ln J) g_iL g_kJ
        m = self.mu - c
        A = np.empty((n, 2, 2, 2, 2))
        for i in range(2):
            for J_ in range(2):
                for k in range(2):
                    for L in range(2):
                        a = self.lam * (g[i][J_] * g[k][L]) + m * (g[i][L] * g[k][J_])
                        if i == k and J_ == L:
                            a = a + self.mu
                        A[:, i, J_, k, L] = a
        return F, S, P, W, A


MATERIALS = {"svk": SaintVenantKirchhoff, "neo-hookean": NeoHookean}
#: the default law: neo-Hookean, elliptic at every stretch (SVK has no equilibrium once the
#: needle zone resolves the compression beside the entry)
DEFAULT_MATERIAL = "neo-hookean"


def smallest_acoustic_eigenvalue(material: SaintVenantKirchhoff | NeoHookean,
                                 grad_u: NDArray[np.float64], directions: int = 181
                                 ) -> np.ndarray:
    """Per point, min over unit n of the smallest eigenvalue of the acoustic tensor
    Q_ik(n) = A_iJkL n_J n_L (A: ``material.tangent``): below 0 the law has lost
    ellipticity there (strong ellipticity, sampled over ``directions`` angles in [0, pi]).

    Args:
        material: a law of ``MATERIALS``.
        grad_u: (n, 2, 2) float displacement gradients, dimensionless.
        directions: angles sampled.

    Returns:
        (n,) float, MPa.
    """
    F, S, _ = material.stress(grad_u)
    angles = np.linspace(0.0, np.pi, directions)
    n = np.column_stack([np.cos(angles), np.sin(angles)])
    Q = np.einsum("ciJkL,aJ,aL->caik", material.tangent(F, S), n, n)
    return np.linalg.eigvalsh(Q)[..., 0].min(axis=1)
