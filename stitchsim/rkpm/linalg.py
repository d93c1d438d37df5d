"""Sparse linear solves: MKL PARDISO where available, SciPy's SuperLU otherwise.

The tissue stiffness is symmetric without fixed edges and non-symmetric (but
structurally symmetric) with them (the Petrov-Galerkin boundary term, see
``discretization``). PARDISO runs in real-symmetric-indefinite mode (mtype -2,
Bunch-Kaufman pivoting, so a slightly indefinite tangent near a buckling load
still factors) or real-non-symmetric mode (mtype 11). The symbolic analysis
(fill-reducing METIS ordering) is done once per sparsity pattern and reused:
the pattern of a total-Lagrangian model never changes. Without pypardiso
(non-x86-64 platforms) SciPy's SuperLU factors the matrix.
"""

from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: pypardiso, once ``_pardiso_module`` has imported it (False: not importable here)
_PYPARDISO = None


def _pardiso_module():
    """pypardiso, imported on first use (None where it cannot be: no wheel, or no MKL
    runtime). Before the import, which loads MKL, it sets what MKL and pypardiso read once:

    - ``MKL_CBWR = AUTO,STRICT`` (unless set): MKL's conditional numerical reproducibility;
      without it PARDISO's threaded factorisation rounds differently from run to run;
    - ``PYPARDISO_MKL_RT``: where the ``mkl`` wheel put ``libmkl_rt`` (``_locate_mkl_runtime``).
    """
    global _PYPARDISO
    if _PYPARDISO is None:
        os.environ.setdefault("MKL_CBWR", "AUTO,STRICT")
        _locate_mkl_runtime()
        try:  # pragma: no cover - depends on the platform
            import pypardiso

            _PYPARDISO = pypardiso
        except Exception:  # ImportError, or OSError when the MKL runtime cannot be loaded
            _PYPARDISO = False
    return _PYPARDISO or None


_CONTROLLER = None


def single_threaded_openblas():
    """A context in which OpenBLAS (NumPy's BLAS in the PyPI wheels) runs one thread; MKL
    (PARDISO) keeps its threads.

    The dense products of a Newton step are small (n x 40 by 40 columns): threading them
    gains nothing, and on a busy machine OpenBLAS threads spin while they wait for each
    other, which makes these small products many times slower. A no-op where NumPy uses
    another BLAS.

    Returns:
        A threadpoolctl context manager (``with single_threaded_openblas(): ...``).
    """
    global _CONTROLLER
    from threadpoolctl import ThreadpoolController

    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.select(internal_api="openblas").limit(limits=1)


def _locate_mkl_runtime() -> None:
    """Point pypardiso at MKL's runtime library (``PYPARDISO_MKL_RT``) where the ``mkl``
    wheel put it, ``sys.prefix/lib``. Otherwise every new PyPardisoSolver, after
    ``ctypes.util.find_library`` misses a library outside the system paths, globs the
    whole environment recursively for it. A path already set is left alone, and where none
    is found pypardiso searches as before."""
    import glob
    import sys

    if os.environ.get("PYPARDISO_MKL_RT"):
        return
    found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*"))
                   + glob.glob(os.path.join(sys.prefix, "Library", "bin", "mkl_rt*.dll")),
                   key=len)
    if found:
        os.environ["PYPARDISO_MKL_RT"] = found[0]


class _MKLThreads:
    """MKL's thread count through its C interface (the lower-case names of ``mkl_rt`` are
    the Fortran ones, which take pointers)."""

    def __init__(self, lib):
        import ctypes

        self._get = lib.MKL_Get_Max_Threads
        self._get.restype = ctypes.c_int
        self._get.argtypes = []
        self._set_local = lib.MKL_Set_Num_Threads_Local
        self._set_local.restype = ctypes.c_int
        self._set_local.argtypes = [ctypes.c_int]

    def get_max_threads(self) -> int:
        return int(self._get())

    def set_local(self, threads: int) -> int:
        """This thread's MKL thread count (0: the global one again); returns the previous."""
        return int(self._set_local(int(threads)))


#: MKL threads per PARDISO solver. One: the factors of these 5 000 - 60 000-dof tangents
#: gain little from a second thread, and MKL's busy-waiting threads double the wall time as
#: soon as another process shares the two cores (``bench/insertion.py --threads``).
PARDISO_THREADS = 1


def available_backends() -> list[str]:
    """Linear-solver backends usable on this machine, fastest first."""
    return (["pardiso"] if _pardiso_module() is not None else []) + ["superlu"]


def default_backend() -> str:
    """The fastest backend available here (PARDISO where pypardiso loads, else SuperLU)."""
    return available_backends()[0]


class PardisoCall:
    """MKL PARDISO for one sequence of matrices: pypardiso's solver object (its handle
    ``pt``, ``iparm``, ``perm`` and the loaded ``mkl_pardiso``), called directly.

    pypardiso's public ``solve`` hashes the matrix and rebuilds its 1-based index arrays
    at every call (two copies of the index arrays per solve); this class takes index
    arrays made once per pattern and the values in the factors'
    precision, so it reads pypardiso's private attributes (``_mkl_pardiso``, ``_pt_type``):
    they are confined here. ``tests/test_rkpm_linalg.py`` checks its solves against SciPy.

    Settings (``iparm``, 1-based): (1) = 1 use these; (2) = 2 METIS nested dissection;
    (10) pivot perturbation 1e-8 (symmetric, Bunch-Kaufman) / 1e-13 (non-symmetric);
    (11), (13) = 0 no scaling or weighted matching (for saddle-point matrices, which ours
    are not; they only add time); (24) = 1 the two-level factorisation, whose layout makes
    a one-vector solve faster; (25) = 0 sequential solve; (28) single precision when
    asked.

    Every call runs on the MKL thread count the solver was made with (``threads``,
    default ``PARDISO_THREADS``, at most MKL's maximum): two-level factors solved on another
    count give wrong solutions (e.g. factored on 2 threads and solved on 1 under a
    threadpoolctl limit).

    Args:
        symmetric: real symmetric indefinite (mtype -2; the upper triangle is passed)
            rather than real non-symmetric (mtype 11).
        single_precision: factor and solve in float32.
        threads: MKL threads of every call (None: ``PARDISO_THREADS``).

    Raises:
        ValueError: PARDISO is not available here (no pypardiso or no MKL runtime).
    """

    def __init__(self, symmetric: bool, single_precision: bool = False,
                 threads: int | None = None):
        pypardiso = _pardiso_module()
        if pypardiso is None:
            raise ValueError("PARDISO is not available here (no pypardiso or no MKL runtime)")
        self._error_type = pypardiso.pardiso_wrapper.PyPardisoError
        self._solver = pypardiso.PyPardisoSolver(mtype=-2 if symmetric else 11)
        for index, value in self.settings(symmetric, single_precision):
            self._solver.set_iparm(index, value)
        self._mkl = _MKLThreads(self._solver.libmkl)
        count = PARDISO_THREADS if threads is None else int(threads)
        self.threads = max(1, min(count, self._mkl.get_max_threads()))

    @staticmethod
    def settings(symmetric: bool, single_precision: bool = False
                 ) -> tuple[tuple[int, int], ...]:
        """The (1-based iparm index, value) pairs set (see the class docstring).

        Args:
            symmetric: the real symmetric indefinite mode (pivot perturbation 1e-8) rather
                than the non-symmetric one (1e-13).
            single_precision: iparm(28) = 1.

        Returns:
            The pairs, in iparm order.
        """
        return ((1, 1), (2, 2), (10, 8 if symmetric else 13), (11, 0), (13, 0), (24, 1),
                (25, 0), (28, 1 if single_precision else 0))

    def __call__(self, phase: int, values: np.ndarray, ia: np.ndarray, ja: np.ndarray,
                 b: np.ndarray) -> np.ndarray:
        """One PARDISO call.

        Args:
            phase: 12 analyse and factor, 22 factor, 33 solve.
            values: (nnz,) the CSR values PARDISO reads (float64, or float32 in single
                precision).
            ia: (n + 1,) int32 1-based CSR row pointers.
            ja: (nnz,) int32 1-based CSR column indices.
            b: (n, m) right-hand sides.

        Returns:
            (n, m) float64 solutions (zeros for the factorisation phases).

        Raises:
            PyPardisoError: PARDISO returned a non-zero error code.
        """
        import ctypes

        p = self._solver
        b = np.asfortranarray(b, dtype=values.dtype)
        x = np.zeros_like(b)
        error = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        f64 = ctypes.POINTER(ctypes.c_double)

        def c(value: int):
            return ctypes.byref(ctypes.c_int32(value))

        previous = self._mkl.set_local(self.threads)
        try:
            p._mkl_pardiso(p.pt.ctypes.data_as(ctypes.POINTER(p._pt_type[0])), c(1), c(1),
                           c(p.mtype), c(phase), c(len(ia) - 1), values.ctypes.data_as(f64),
                           ia.ctypes.data_as(i32), ja.ctypes.data_as(i32),
                           p.perm.ctypes.data_as(i32), c(b.shape[1]),
                           p.iparm.ctypes.data_as(i32), c(0), b.ctypes.data_as(f64),
                           x.ctypes.data_as(f64), ctypes.byref(error))
        finally:
            self._mkl.set_local(previous)
        if error.value != 0:
            raise self._error_type(error.value)
        return x if values.dtype == np.float64 else x.astype(np.float64)

    def free_memory(self) -> None:
        """Release the analysis and the factors (a new sparsity pattern comes next)."""
        self._solver.free_memory(everything=True)


class SparseSolver:
    """Factor-and-solve for a sequence of matrices sharing one sparsity pattern.

    ``factorize(K)`` takes the full (both triangles) CSR matrix with sorted indices;
    ``solve(b)`` solves K x = b for one (n,) or several (n, m) right-hand sides.

    Args:
        backend: "pardiso" or "superlu"; None: ``default_backend()``.
        symmetric: promises K = K^T (only the upper triangle is then used).
        single_precision: (PARDISO only; SuperLU ignores it) factor and solve in single
            precision (iparm 28): solutions to about 1e-5 relative, for a preconditioner
            (the Krylov path's GMRES on the exact tangent needs no more), at less time per
            solve.
        threads: MKL threads of PARDISO's calls (default ``PARDISO_THREADS``, read when the
            solver is made; at most MKL's maximum); every call of one solver runs on the
            same count, since two-level factors solved on another count give wrong
            solutions.

    Raises:
        ValueError: ``backend`` is not available here.
    """

    def __init__(self, backend: str | None = None, symmetric: bool = True,
                 single_precision: bool = False, threads: int | None = None):
        self.backend = backend or default_backend()
        self.symmetric = symmetric
        self.single_precision = bool(single_precision)
        if self.backend not in available_backends():
            raise ValueError(f"linear solver backend {self.backend!r} is not available here "
                             f"(have: {', '.join(available_backends())})")
        self._pattern: tuple[np.ndarray, np.ndarray] | None = None
        self._upper_index: np.ndarray | None = None
        self._upper: sp.csr_matrix | None = None
        self._one_based: tuple[np.ndarray, np.ndarray] | None = None
        self._mirror: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._lu = None
        #: a reused factorisation's state (``solver._krylov_step``): True until the
        #: first ``factorize`` and whenever a Krylov solve asks for a fresh one
        self.needs_factor = True
        self.factorizations = 0
        self.krylov_iterations = 0  # GMRES iterations, over ``krylov_solves`` solves
        self.krylov_solves = 0
        #: K^-1 e per constant column e of the current factorisation (``solve_cached``):
        #: the key's row of ``_store`` (rows: solutions)
        self._cache: dict[bytes, int] = {}
        self._store: np.ndarray | None = None
        #: (the columns of the last ``_cached_slots`` call, their slots): the same sparse
        #: matrix object again, with no factorisation between, has the same slots
        self._slots_memo: tuple[sp.spmatrix, np.ndarray] | None = None
        if self.backend == "pardiso":
            self._pardiso = PardisoCall(symmetric, self.single_precision, threads)
            self._analysed = False

    def factorize(self, matrix: sp.csr_matrix) -> None:
        """Factor K (reusing the symbolic analysis when the sparsity pattern is the last
        one's); clears the ``solve_cached`` cache.

        Args:
            matrix: (n, n) CSR, both triangles, sorted indices.

        Raises:
            FloatingPointError: the matrix has non-finite entries.
        """
        if not np.all(np.isfinite(matrix.data)):
            raise FloatingPointError("non-finite entries in the stiffness matrix")
        self._cache.clear()
        self._slots_memo = None
        self.needs_factor = False
        self.factorizations += 1
        if self.backend == "superlu":
            self._lu = spla.splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A")
            return
        same = self._same_pattern(matrix)
        if not same:
            self._pattern = (matrix.indptr.copy(), matrix.indices.copy())
            if self._analysed:
                self._pardiso.free_memory()
                self._analysed = False
        if not self.symmetric:
            self._upper = matrix  # the full matrix
        else:
            if not same:
                self._set_pattern(matrix)
            self._upper.data = matrix.data[self._upper_index]
        if not same or self._one_based is None:
            # PARDISO's 1-based index arrays, made once per pattern (pypardiso's own call
            # makes them at every call, most of a small solve's time)
            self._one_based = (self._upper.indptr.astype(np.int32) + 1,
                               self._upper.indices.astype(np.int32) + 1)
        # the values PARDISO reads, in the factors' precision (converted once per factorisation)
        self._values = self._upper.data.astype(np.float32 if self.single_precision
                                               else np.float64, copy=False)
        self._call(22 if self._analysed else 12, np.zeros((matrix.shape[0], 1)))
        self._analysed = True

    def _call(self, phase: int, b: np.ndarray) -> np.ndarray:
        ia, ja = self._one_based
        return self._pardiso(phase, self._values, ia, ja, b)

    def factorize_symmetric_part(self, matrix: sp.csr_matrix) -> None:
        """Factor (K + K^T) / 2 of a structurally symmetric K (a symmetric solver only):
        a preconditioner for a nearly symmetric K at half the cost of its LU factors.

        Args:
            matrix: (n, n) CSR K, both triangles, sorted indices.

        Raises:
            ValueError: the solver is not symmetric, or K is not structurally symmetric.
        """
        if not self.symmetric:
            raise ValueError("factorize_symmetric_part needs a symmetric solver")
        if self._mirror is None or not self._same_pattern(matrix):
            n = matrix.shape[0]
            rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(matrix.indptr))
            columns = matrix.indices.astype(np.int64)  # row * n overflows int32 past 46 340
            keys = rows * n + columns
            transposed = columns * n + rows
            mirror = np.searchsorted(keys, transposed)
            if np.any(mirror >= len(keys)) or np.any(keys[np.minimum(mirror, len(keys) - 1)]
                                                     != transposed):
                raise ValueError("the matrix is not structurally symmetric")
            self._mirror = (matrix.indptr.copy(), matrix.indices.copy(), mirror)
        indptr, indices, mirror = self._mirror
        sym = sp.csr_matrix((0.5 * (matrix.data + matrix.data[mirror]), indices, indptr),
                            shape=matrix.shape)
        sym.has_sorted_indices = True
        self.factorize(sym)

    def _set_pattern(self, matrix: sp.csr_matrix) -> None:
        coo_row = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
        upper = matrix.indices >= coo_row
        self._upper_index = np.flatnonzero(upper)
        counts = np.bincount(coo_row[upper], minlength=matrix.shape[0])
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self._upper = sp.csr_matrix(
            (matrix.data[self._upper_index], matrix.indices[upper].astype(np.int32), indptr),
            shape=matrix.shape,
        )

    def _same_pattern(self, matrix: sp.csr_matrix) -> bool:
        """Same sparsity pattern as the last factorised matrix (the analysis can be reused)."""
        if self._pattern is None:
            return False
        indptr, indices = self._pattern
        return (len(indptr) == len(matrix.indptr) and len(indices) == len(matrix.indices)
                and np.array_equal(indptr, matrix.indptr)
                and np.array_equal(indices, matrix.indices))

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """K^-1 b with the current factorisation.

        Args:
            rhs: (n,) or (n, m) float right-hand sides.

        Returns:
            The solutions, the shape of ``rhs``.
        """
        rhs = np.asarray(rhs, dtype=float)
        if self.backend == "superlu":
            return self._lu.solve(rhs)
        x = self._call(33, rhs if rhs.ndim == 2 else rhs[:, None])
        return np.ascontiguousarray(x) if rhs.ndim == 2 else x[:, 0]

    def _cached_slots(self, columns: sp.csc_matrix) -> np.ndarray:
        """Rows of ``self._store`` that hold K^-1 e for each column e of ``columns`` (solved
        now for the columns not yet seen since the last ``factorize``, duplicates once).
        Entries unused by this call are dropped when the cache holds more than 8 besides
        this call's, so it holds what the current constraints need (two columns per track
        point) and little more. A caller passes the same matrix object only for the same
        columns (a constraint set's E is constant): its slots are then reused without
        hashing the columns again."""
        memo = self._slots_memo
        if memo is not None and memo[0] is columns:  # the same E again (a step's Newton)
            return memo[1]
        given = columns
        columns = sp.csc_matrix(columns)
        columns.sort_indices()
        keys = [columns.indices[a:b].tobytes() + columns.data[a:b].tobytes()
                for a, b in zip(columns.indptr[:-1], columns.indptr[1:], strict=True)]
        cache = self._cache
        todo: dict[bytes, int] = {}
        for j, key in enumerate(keys):
            if key not in cache and key not in todo:
                todo[key] = j
        if todo:
            sol = self.solve(columns[:, list(todo.values())].toarray())
            used = len(cache)
            need = used + len(todo)
            n = columns.shape[0]
            if self._store is None or self._store.shape[1] != n or self._store.shape[0] < need:
                grown = np.empty((max(2 * need, 64), n))
                if self._store is not None and self._store.shape[1] == n:
                    grown[:used] = self._store[:used]
                self._store = grown
            self._store[used:need] = sol.T
            for i, key in enumerate(todo):
                cache[key] = used + i
        if len(cache) > len(set(keys)) + 8:  # compact the store to this call's entries
            kept = list(dict.fromkeys(keys))
            rows = np.fromiter((cache[key] for key in kept), dtype=np.int64, count=len(kept))
            self._store[:len(rows)] = self._store[rows]
            self._cache = cache = {key: i for i, key in enumerate(kept)}
        slots = np.fromiter((cache[key] for key in keys), dtype=np.int64, count=len(keys))
        self._slots_memo = (given, slots)
        return slots

    def solve_cached(self, columns: sp.csc_matrix) -> np.ndarray:
        """K^-1 E for sparse columns E, each column solved once per factorisation:
        columns seen since the last ``factorize`` (same indices and values) come from a
        cache, the others are solved together (see ``_cached_slots``).

        Args:
            columns: (n, p) sparse E.

        Returns:
            (n, p) float K^-1 E.
        """
        slots = self._cached_slots(columns)
        if len(slots) == 0:
            return np.zeros((columns.shape[0], 0))
        return np.ascontiguousarray(self._store[slots].T)

    def solve_cached_combination(self, columns: sp.csc_matrix, coefficients: sp.spmatrix
                                 ) -> np.ndarray:
        """K^-1 E C for sparse columns E (cached as in ``solve_cached``) and sparse
        coefficients C: one sparse product with the cached solutions, whose rows C^T picks
        by remapping its column indices (no gather of K^-1 E).

        Args:
            columns: (n, p) sparse E.
            coefficients: (p, k) sparse C.

        Returns:
            (n, k) float K^-1 E C.
        """
        slots = self._cached_slots(columns)
        ct = sp.csr_matrix(coefficients.T)
        if len(slots) == 0 or ct.nnz == 0:
            return np.zeros((columns.shape[0], ct.shape[0]), order="F")
        used = len(self._cache)
        picked = sp.csr_matrix((ct.data, slots[ct.indices], ct.indptr), shape=(ct.shape[0], used))
        return (picked @ self._store[:used]).T
