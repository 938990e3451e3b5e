"""The elastomer's mechanics: how the gel surface deforms around what presses into it.

A GelSight gel is a soft elastic layer bonded to a rigid window. Pressed at a point, its surface sinks like
an elastic half-space's (Boussinesq: as 1/ρ around the load) out to about the layer's thickness, beyond which
the rigid window carries the load and the dent dies out: the surface response to a unit force is taken as
G(ρ) = exp(-ρ/h)/ρ, with h the gel's screening length (about its thickness; per sensor, see `SensorOptics`).

Given the penetration field d (how deep the object reaches into the undeformed gel, mm), the surface u and
the contact pressure p solve the frictionless contact problem

    u = G * p,   p >= 0,   u >= d,   u = d where p > 0,

so the gel touches the object over the contact and is pulled down around it: the contact edge is not where
the object meets the undeformed surface but further in, and outside it the gel slopes down over a width set
by h. This is what draws the edge of a real press (README, "Fidelity").

It is solved by Polonsky and Keer's constrained conjugate gradient (Wear 231, 1999) on a coarse grid of
CELL_MM cells (the spread is smooth on that scale), with FFT convolution (OpenCV's, float32); at the render
resolution the surface is max(d, upsampled u): inside the contact it is the object itself, relief included.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

CELL_MM = 0.236  # solver grid: 8 px of the 640x480 GelSight (80x60 cells over its 19 x 14 mm)
KERNEL_REACH = 4.0  # the kernel is cut at this many screening lengths (its weight there: e^-4 / 4h)
TOLERANCE_MM = 1e-3  # largest misfit |u - d| on the contact at convergence (1 µm)
MAX_ITERATIONS = 60
OVERLAP_MM = 1e-7  # a gap below -this is an overlap to remove
TAIL_FLOOR_MM = 0.002  # the far tail is lowered by this and cut at 0: the rest of the sensor stays exactly flat


class GelLayer:
    """The contact solver for one gel at one render resolution (grid and kernel spectrum made once)."""

    def __init__(self, height_px: int, width_px: int, mm_per_px: float, screening_mm: float):
        self.height, self.width = int(height_px), int(width_px)
        self.mm_per_px = float(mm_per_px)
        self.screening_mm = float(screening_mm)
        self.cell_px = max(CELL_MM / self.mm_per_px, 1.0)
        self.grid = (max(int(round(self.height / self.cell_px)), 1), max(int(round(self.width / self.cell_px)), 1))
        cell_mm_y = self.height * self.mm_per_px / self.grid[0]
        cell_mm_x = self.width * self.mm_per_px / self.grid[1]
        self.cell_mm = math.sqrt(cell_mm_x * cell_mm_y)
        pad = int(math.ceil(KERNEL_REACH * self.screening_mm / self.cell_mm))
        self.fft_shape = (cv2.getOptimalDFTSize(self.grid[0] + pad), cv2.getOptimalDFTSize(self.grid[1] + pad))
        self.kernel_spectrum = cv2.dft(self._kernel().astype(np.float32))  # CCS-packed, for cv2.mulSpectrums
        self.kernel_sum = float(self._kernel().sum())
        self._padded = np.zeros(self.fft_shape, np.float32)

    def _kernel(self) -> np.ndarray:
        """G on the periodic FFT grid, cell-integrated (the 1/ρ singularity of the own cell in closed form)."""
        n0, n1 = self.fft_shape
        iy = np.fft.fftfreq(n0) * n0
        ix = np.fft.fftfreq(n1) * n1
        rho = np.hypot(*np.meshgrid(iy, ix, indexing="ij")) * self.cell_mm
        h = self.screening_mm
        g = np.exp(-rho / h) / np.maximum(rho, 1e-12) * self.cell_mm**2
        g[0, 0] = 4.0 * math.asinh(1.0) * self.cell_mm  # ∫∫ over a square cell of 1/ρ = 4 ln(1+√2) × side
        g[rho > KERNEL_REACH * h] = 0.0
        return g

    def convolve(self, pressure: np.ndarray) -> np.ndarray:
        """G * pressure on the solver grid (zero-padded: no wrap-around within the kernel's reach)."""
        padded = self._padded
        padded[:self.grid[0], :self.grid[1]] = pressure
        spectrum = cv2.mulSpectrums(cv2.dft(padded), self.kernel_spectrum, 0)
        out = cv2.idft(spectrum, flags=cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT)
        return out[:self.grid[0], :self.grid[1]].astype(np.float64)

    def solve(self, penetration_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """(surface u, pressure p, iterations) on the solver grid for a penetration field on that grid."""
        d = penetration_mm.astype(np.float64)
        p = np.where(d > 0.0, d / self.kernel_sum, 0.0)  # any positive start will do
        u = self.convolve(p)
        direction = np.zeros_like(d)
        norm_old, conjugate = 1.0, False
        for iteration in range(1, MAX_ITERATIONS + 1):
            gap = u - d
            active = p > 0.0
            if not active.any():
                return np.zeros_like(d), p, iteration
            norm = float((gap[active] ** 2).sum())
            scale = norm / norm_old if conjugate else 0.0
            direction = np.where(active, gap + scale * direction, 0.0)
            norm_old = norm
            response = self.convolve(direction)
            curvature = float((response[active] * direction[active]).sum())
            if curvature <= 0.0:
                break
            step = float((gap[active] * direction[active]).sum()) / curvature
            p = np.maximum(p - step * direction, 0.0)
            # not pressed, yet the object reaches below the gel: press there (FFT round-off is no overlap)
            overlap = (p == 0.0) & (gap < -OVERLAP_MM)
            conjugate = not overlap.any()
            p[overlap] -= step * gap[overlap]
            u = self.convolve(p)
            misfit = np.abs(u - d)[p > 0.0]
            if conjugate and (misfit.size == 0 or float(misfit.max()) < TOLERANCE_MM):
                return u, p, iteration
        return u, p, MAX_ITERATIONS

    def surface(self, penetration_mm: np.ndarray) -> np.ndarray:
        """The gel surface's displacement (mm, >= 0) at the render resolution for a penetration field there."""
        d = np.asarray(penetration_mm, np.float32)
        if not (d > 0.0).any():
            return np.zeros_like(d)
        coarse = cv2.resize(d, (self.grid[1], self.grid[0]), interpolation=cv2.INTER_AREA)
        u, _, _ = self.solve(coarse)
        spread = cv2.resize(u.astype(np.float32), (self.width, self.height), interpolation=cv2.INTER_LINEAR)
        # WHY the floor: a 2 µm dent is no slope the sensor shows (its tail slopes are ~1e-3, under the
        # calibration's flat bin), but left in it would make every row of the image a row to render
        spread -= TAIL_FLOOR_MM
        return np.maximum(d, spread, out=spread)
