"""Compile a fuzzy system into a lookup table: the evaluator the control loop calls.

``compile_system(system)`` samples the EXACT engine (:meth:`FuzzySystem.evaluate_array`) on a
uniform grid over the input universe(s) and returns a :class:`CompiledFuzzy`:

- 1 input: dense 1-D table, linear interpolation. The number of cells is a multiple of the
  smallest count that puts every input-set corner on a grid point (the control surface's kinks
  then sit on table points, only its curvature is interpolated) and is doubled until the error at
  every cell midpoint (where linear interpolation of a smooth function errs most) is below tol/2.
  Default tol 2e-5 (command units); the paper controller compiles to 2048 cells (2049 points,
  midpoint error 6.7e-6; 1024 cells would give 2.6e-5).
- 2 inputs: a grid with the same number of cells per corner interval on both axes, interpolated
  piecewise-linearly on two triangles per cell, the cell's diagonal chosen from the exact value
  at its centre (data-dependent triangulation). AND = min puts kinks of the surface on the
  diagonals of the corner squares, which are cell diagonals of this grid, so the triangles follow
  them where a bilinear patch would round them off (measured on fuzzy_pd.toml, 7x7 rules, at
  257 x 257 points: bilinear 5.9e-3, triangles 1.6e-3 max error on 400 000 random inputs).
  ``interpolation="bilinear"`` is kept for comparison. Cells double until the error at the cell
  centres and at 8192 seeded random points is below tol/2; default tol 4e-3 (0.2 % of a [-1, 1]
  command), cap 512 cells per axis. 2e-5 in 2-D would take ~2300 x 2300 points: the curvature
  of the centroid surface, not the kinks, sets the size.

Inputs are clipped to the universe exactly like the exact engine clips them, so table and engine
agree everywhere, not only inside. The scalar path (``evaluate`` / ``scalar()``) is pure Python
on lists (numpy scalar calls cost ~1 us each): ~0.2-0.4 us per call in CPython. A NaN input raises
:class:`FuzzyInputError`. ``evaluate_array`` is the numpy path for arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
import numpy.typing as npt

from controller.fuzzy.engine import FuzzySystem, Variable
from controller.fuzzy.errors import FuzzyDefinitionError, FuzzyInputError

__all__ = ["CompiledFuzzy", "compile_system"]

FloatArray = npt.NDArray[np.float64]
Interpolation = Literal["linear", "bilinear", "triangles"]
TOL_1D = 2e-5
TOL_2D = 4e-3
MAX_CELLS_1D = 1 << 16
MAX_CELLS_2D = 512
_RANDOM_CHECKS_2D = 8192


class CompiledFuzzy:
    """Table form of a :class:`FuzzySystem` (1 or 2 inputs, any number of outputs).

    Attributes: ``axes`` (grid per input, SI units of the inputs), ``tables`` (n_outputs,
    n0 [, n1] points), ``diagonal`` ((n0-1, n1-1) bool, True = cell split along (i,j)-(i+1,j+1),
    2-D triangles only), ``max_error`` (largest |table - exact| seen at the verification points
    during compilation), ``tol``.
    ``evaluate(*x) -> tuple`` (all outputs) and ``scalar(out)(*x) -> float`` are the fast paths.
    """

    def __init__(
        self,
        system: FuzzySystem,
        axes: tuple[FloatArray, ...],
        tables: FloatArray,
        interpolation: Interpolation,
        max_error: float,
        tol: float,
        diagonal: npt.NDArray[np.bool_] | None = None,
    ) -> None:
        self.system = system
        self.axes = axes
        self.tables = tables
        self.interpolation = interpolation
        self.max_error = max_error
        self.tol = tol
        self.diagonal = diagonal
        self.input_names = system.input_names
        self.output_names = system.output_names
        self.evaluate: Callable[..., tuple[float, ...]]
        if len(axes) == 1:
            self.evaluate = _make_1d(system.inputs[0], axes[0], list(tables))
        else:
            self.evaluate = _make_2d(system.inputs, axes, tables, diagonal)

    @property
    def n_points(self) -> int:
        return int(self.tables[0].size)

    def __call__(self, *x: float) -> tuple[float, ...]:
        return self.evaluate(*x)

    def scalar(self, output: str | int = 0) -> Callable[..., float]:
        """A fast evaluator of one output: ``f(x) -> float`` (1 input) or ``f(x, y)``."""
        o = output if isinstance(output, int) else self.output_names.index(output)
        if len(self.axes) == 1:
            return _make_1d_single(self.system.inputs[0], self.axes[0], self.tables[o])
        return _make_2d_single(self.system.inputs, self.axes, self.tables[o], self.diagonal)

    def packed(self, output: str | int = 0) -> FloatArray:
        """One output of a 2-input table as one float64 vector, for numba kernels that do the
        lookup of :meth:`scalar` themselves (controller.control.rate_kernel): ``[lo_x,
        n_x / width_x, n_x, lo_y, n_y / width_y, n_y, has_diagonal, z (row-major, (n_x + 1) x
        (n_y + 1)), diagonal (n_x x n_y, 1.0 = main) if has_diagonal]``."""
        if len(self.axes) != 2:
            raise FuzzyDefinitionError(
                f"system {self.system.name!r}: only 2-input tables pack (got {len(self.axes)})"
            )
        o = output if isinstance(output, int) else self.output_names.index(output)
        gx, gy = self.axes
        nx, ny = gx.size - 1, gy.size - 1
        lox, loy = float(gx[0]), float(gy[0])
        head = [
            lox,
            nx / (float(gx[-1]) - lox),
            float(nx),
            loy,
            ny / (float(gy[-1]) - loy),
            float(ny),
            0.0 if self.diagonal is None else 1.0,
        ]
        parts = [np.array(head), np.asarray(self.tables[o], dtype=np.float64).ravel()]
        if self.diagonal is not None:
            parts.append(self.diagonal.ravel().astype(np.float64))
        return np.ascontiguousarray(np.concatenate(parts))

    def evaluate_array(self, *x: npt.ArrayLike) -> FloatArray:
        """Table outputs for arrays (broadcast, flattened): shape (n_outputs, N)."""
        if len(x) != len(self.axes):
            raise FuzzyInputError(f"compiled system takes {len(self.axes)} input(s), got {len(x)}")
        arrs = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64).ravel() for a in x))
        for var, a in zip(self.system.inputs, arrs, strict=True):
            if np.isnan(a).any():
                raise FuzzyInputError(f"input {var.name!r} contains NaN")
        if len(self.axes) == 1:
            g = self.axes[0]
            return np.stack([np.interp(arrs[0], g, t) for t in self.tables])
        return _interp_2d(self.axes, self.tables, arrs[0], arrs[1], self.diagonal)

    def __repr__(self) -> str:
        shape = "x".join(str(a.size) for a in self.axes)
        return (
            f"CompiledFuzzy({self.system.name!r}, {shape} {self.interpolation}, "
            f"max_error={self.max_error:.2e})"
        )


# --------------------------------------------------------------------------- compile
def _aligned_base(var: Variable, limit: int = 4096) -> int:
    """Smallest cell count putting every corner of ``var``'s piecewise-linear sets on the grid."""
    width = var.hi - var.lo
    offs = [(p - var.lo) / width for mf in var.mfs if mf.piecewise_linear for p in mf.points()]
    for m in range(1, limit + 1):
        if all(abs(o * m - round(o * m)) < 1e-9 * m for o in offs):
            return m
    return 1


def _cells(base: int, minimum: int) -> int:
    n = base
    while n < minimum:
        n *= 2
    return n


def compile_system(
    system: FuzzySystem,
    tol: float | None = None,
    max_cells: int | None = None,
    interpolation: Interpolation | None = None,
) -> CompiledFuzzy:
    """Tabulate ``system`` (1 or 2 inputs) to within ``tol`` of the exact engine.

    Raises :class:`FuzzyDefinitionError` if more than ``max_cells`` cells (per axis) would be
    needed, or the system has more than 2 inputs.
    """
    n_in = len(system.inputs)
    if n_in == 1:
        return _compile_1d(system, TOL_1D if tol is None else tol, max_cells or MAX_CELLS_1D)
    if n_in == 2:
        return _compile_2d(
            system,
            TOL_2D if tol is None else tol,
            max_cells or MAX_CELLS_2D,
            interpolation or "triangles",
        )
    raise FuzzyDefinitionError(
        f"system {system.name!r}: only 1- or 2-input systems compile to tables "
        f"(got {n_in}); call system.evaluate instead"
    )


def _check_tol(tol: float) -> None:
    if not (math.isfinite(tol) and tol > 0):
        raise FuzzyDefinitionError(f"tolerance {tol!r} must be a positive number")


def _compile_1d(system: FuzzySystem, tol: float, max_cells: int) -> CompiledFuzzy:
    _check_tol(tol)
    var = system.inputs[0]
    n = _cells(_aligned_base(var), 16)
    grid = np.linspace(var.lo, var.hi, n + 1)
    values = system.evaluate_array(grid)
    while True:
        mids = 0.5 * (grid[:-1] + grid[1:])
        exact = system.evaluate_array(mids)
        err = float(np.max(np.abs(exact - 0.5 * (values[:, :-1] + values[:, 1:]))))
        if err <= 0.5 * tol:
            return CompiledFuzzy(system, (grid,), values, "linear", err, tol)
        if 2 * n > max_cells:
            raise FuzzyDefinitionError(
                f"system {system.name!r}: table error {err:.2e} at {n} cells exceeds "
                f"tol/2 = {0.5 * tol:.2e}; raise max_cells ({max_cells}) or tol"
            )
        # the midpoints become grid points of the doubled table
        new_grid = np.empty(2 * n + 1)
        new_grid[0::2], new_grid[1::2] = grid, mids
        new_values = np.empty((values.shape[0], 2 * n + 1))
        new_values[:, 0::2], new_values[:, 1::2] = values, exact
        grid, values, n = new_grid, new_values, 2 * n


def _compile_2d(
    system: FuzzySystem, tol: float, max_cells: int, interpolation: Interpolation
) -> CompiledFuzzy:
    _check_tol(tol)
    if interpolation not in ("bilinear", "triangles"):
        raise FuzzyDefinitionError(f"2-input interpolation {interpolation!r} unknown")
    vx, vy = system.inputs
    bx, by = _aligned_base(vx), _aligned_base(vy)
    nx, ny = bx, by
    while min(nx, ny) < 32:
        nx, ny = 2 * nx, 2 * ny
    rng = np.random.default_rng(20220101)
    px = rng.uniform(vx.lo, vx.hi, _RANDOM_CHECKS_2D)
    py = rng.uniform(vy.lo, vy.hi, _RANDOM_CHECKS_2D)
    ref = system.evaluate_array(px, py)
    while True:
        gx, gy = np.linspace(vx.lo, vx.hi, nx + 1), np.linspace(vy.lo, vy.hi, ny + 1)
        X, Y = np.meshgrid(gx, gy, indexing="ij")
        n_out = len(system.outputs)
        Z = system.evaluate_array(X.ravel(), Y.ravel()).reshape(n_out, nx + 1, ny + 1)
        CX, CY = np.meshgrid(0.5 * (gx[:-1] + gx[1:]), 0.5 * (gy[:-1] + gy[1:]), indexing="ij")
        C = system.evaluate_array(CX.ravel(), CY.ravel()).reshape(n_out, nx, ny)
        diagonal = None
        if interpolation == "triangles":
            main = np.abs(0.5 * (Z[:, :-1, :-1] + Z[:, 1:, 1:]) - C)
            anti = np.abs(0.5 * (Z[:, 1:, :-1] + Z[:, :-1, 1:]) - C)
            diagonal = np.sum(main, axis=0) <= np.sum(anti, axis=0)
        axes = (gx, gy)
        centre = _interp_2d(axes, Z, CX.ravel(), CY.ravel(), diagonal).reshape(n_out, nx, ny)
        err = max(
            float(np.max(np.abs(centre - C))),
            float(np.max(np.abs(_interp_2d(axes, Z, px, py, diagonal) - ref))),
        )
        if err <= 0.5 * tol:
            return CompiledFuzzy(system, axes, Z, interpolation, err, tol, diagonal)
        if 2 * max(nx, ny) > max_cells:
            raise FuzzyDefinitionError(
                f"system {system.name!r}: table error {err:.2e} at {nx}x{ny} cells exceeds "
                f"tol/2 = {0.5 * tol:.2e}; raise max_cells ({max_cells}) or tol"
            )
        nx, ny = 2 * nx, 2 * ny


# ------------------------------------------------------------------ evaluators
def _interp_2d(
    axes: tuple[FloatArray, ...],
    Z: FloatArray,
    x: FloatArray,
    y: FloatArray,
    diagonal: npt.NDArray[np.bool_] | None,
) -> FloatArray:
    """Vectorised table lookup; Z (n_out, nx+1, ny+1); returns (n_out, N)."""
    gx, gy = axes
    nx, ny = gx.size - 1, gy.size - 1
    tx = np.clip((x - gx[0]) * (nx / (gx[-1] - gx[0])), 0.0, nx)
    ty = np.clip((y - gy[0]) * (ny / (gy[-1] - gy[0])), 0.0, ny)
    i = np.minimum(tx.astype(np.intp), nx - 1)
    j = np.minimum(ty.astype(np.intp), ny - 1)
    fx, fy = tx - i, ty - j
    z00, z10, z01, z11 = Z[:, i, j], Z[:, i + 1, j], Z[:, i, j + 1], Z[:, i + 1, j + 1]
    if diagonal is None:
        out = z00 + fx * (z10 - z00) + fy * ((z01 - z00) + fx * (z11 - z10 - z01 + z00))
        return np.asarray(out, dtype=np.float64)
    main = np.where(
        fx >= fy,
        z00 + fx * (z10 - z00) + fy * (z11 - z10),
        z00 + fy * (z01 - z00) + fx * (z11 - z01),
    )
    anti = np.where(
        fx + fy <= 1.0,
        z00 + fx * (z10 - z00) + fy * (z01 - z00),
        z11 + (1.0 - fx) * (z01 - z11) + (1.0 - fy) * (z10 - z11),
    )
    return np.asarray(np.where(diagonal[i, j], main, anti), dtype=np.float64)


def _nan(var: Variable) -> FuzzyInputError:
    return FuzzyInputError(f"input {var.name!r} is NaN")


def _make_1d_single(var: Variable, grid: FloatArray, table: FloatArray) -> Callable[[float], float]:
    lo = float(grid[0])
    n = grid.size - 1
    inv_h = n / (float(grid[-1]) - lo)
    y0: list[float] = table.tolist()
    s0: list[float] = np.diff(table).tolist()
    f0, l0 = y0[0], y0[-1]

    def one(x: float) -> float:
        t = (x - lo) * inv_h
        if t <= 0.0:
            return f0
        if t >= n:
            return l0
        try:
            i = int(t)
        except ValueError:
            raise _nan(var) from None
        return y0[i] + s0[i] * (t - i)

    return one


def _make_1d(
    var: Variable, grid: FloatArray, tables: list[FloatArray]
) -> Callable[[float], tuple[float, ...]]:
    lo = float(grid[0])
    n = grid.size - 1
    inv_h = n / (float(grid[-1]) - lo)
    ys: list[list[float]] = [t.tolist() for t in tables]
    ss: list[list[float]] = [np.diff(t).tolist() for t in tables]
    first = tuple(y[0] for y in ys)
    last = tuple(y[-1] for y in ys)

    if len(ys) == 2:
        ya, sa, yb, sb = ys[0], ss[0], ys[1], ss[1]

        def two(x: float) -> tuple[float, ...]:
            t = (x - lo) * inv_h
            if t <= 0.0:
                return first
            if t >= n:
                return last
            try:
                i = int(t)
            except ValueError:
                raise _nan(var) from None
            t -= i
            return (ya[i] + sa[i] * t, yb[i] + sb[i] * t)

        return two

    pairs = list(zip(ys, ss, strict=True))

    def many(x: float) -> tuple[float, ...]:
        t = (x - lo) * inv_h
        if t <= 0.0:
            return first
        if t >= n:
            return last
        try:
            i = int(t)
        except ValueError:
            raise _nan(var) from None
        t -= i
        return tuple(y[i] + s[i] * t for y, s in pairs)

    return many


def _make_2d(
    inputs: tuple[Variable, ...],
    axes: tuple[FloatArray, ...],
    tables: FloatArray,
    diagonal: npt.NDArray[np.bool_] | None,
) -> Callable[[float, float], tuple[float, ...]]:
    singles = [_make_2d_single(inputs, axes, t, diagonal) for t in tables]
    if len(singles) == 1:
        f = singles[0]

        def one(x: float, y: float) -> tuple[float, ...]:
            return (f(x, y),)

        return one

    def many(x: float, y: float) -> tuple[float, ...]:
        return tuple(f(x, y) for f in singles)

    return many


def _make_2d_single(
    inputs: tuple[Variable, ...],
    axes: tuple[FloatArray, ...],
    table: FloatArray,
    diagonal: npt.NDArray[np.bool_] | None,
) -> Callable[[float, float], float]:
    vx, vy = inputs
    gx, gy = axes
    nx, ny = gx.size - 1, gy.size - 1
    lox, loy = float(gx[0]), float(gy[0])
    ihx, ihy = nx / (float(gx[-1]) - lox), ny / (float(gy[-1]) - loy)
    stride = ny + 1
    z: list[float] = table.ravel().tolist()
    dg: list[bool] | None = diagonal.ravel().tolist() if diagonal is not None else None

    def one(x: float, y: float) -> float:
        tx = (x - lox) * ihx
        if tx > 0.0:
            if tx < nx:
                i = int(tx)
                fx = tx - i
            else:
                i, fx = nx - 1, 1.0
        elif tx <= 0.0:
            i, fx = 0, 0.0
        else:
            raise _nan(vx)
        ty = (y - loy) * ihy
        if ty > 0.0:
            if ty < ny:
                j = int(ty)
                fy = ty - j
            else:
                j, fy = ny - 1, 1.0
        elif ty <= 0.0:
            j, fy = 0, 0.0
        else:
            raise _nan(vy)
        k = i * stride + j
        z00 = z[k]
        z11 = z[k + stride + 1]
        if dg is None:
            z10 = z[k + stride]
            z01 = z[k + 1]
            return z00 + fx * (z10 - z00) + fy * ((z01 - z00) + fx * (z11 - z10 - z01 + z00))
        if dg[i * ny + j]:
            if fx >= fy:
                return z00 + fx * (z[k + stride] - z00) + fy * (z11 - z[k + stride])
            return z00 + fy * (z[k + 1] - z00) + fx * (z11 - z[k + 1])
        if fx + fy <= 1.0:
            return z00 + fx * (z[k + stride] - z00) + fy * (z[k + 1] - z00)
        return z11 + (1.0 - fx) * (z[k + 1] - z11) + (1.0 - fy) * (z[k + stride] - z11)

    return one
