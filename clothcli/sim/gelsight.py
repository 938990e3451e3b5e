"""GelSight image formation: object penetration (mm) → gel surface → RGB change, from a real Taxim calibration.

Calibration data (the files shipped in the `taxim` package, loaded here; the renderer is our own), one folder
per sensor (`SENSORS`: the lab GelSight of the paper's era, and the GelSight Mini):
- polycalib.npz: for each (slope-angle bin, slope-direction bin) a quadratic polynomial in the pixel position
  per colour channel, giving the intensity change caused by a surface of that normal at that pixel;
- dataPack.npz: the real no-contact frame f0 (and the real ball presses, used by the fidelity check);
- gelmap.npy: the elastomer's dome (pixels of height).
Where the files are absent an analytic three-light Lambertian model stands in.

The gel is an elastic layer: around what presses into it the surface is pulled down too, so the contact edge
and the slope just outside it come from the contact mechanics in `gel.py` (each sensor's gel has its own
screening length), not from the object's outline alone.

Where the gel touches the object its membrane looks different even where it is flat: pressed against the
object it reflects the LEDs differently. The calibration was fitted on pixels in contact, so each bin's
polynomial holds that contact change, and its zero-slope bin holds it alone (on the lab GelSight: a ramp
along each LED's axis, -13 to +25 levels across the image; README, "Fidelity"). So a pixel's change is its
bin's polynomial minus the zero-slope bin's, plus the zero-slope bin's where the gel is in contact: an
untouched gel renders as f0, a touched flat one as the real sensor shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from clothcli.sim.gel import GelLayer

FULL_WIDTH, FULL_HEIGHT = 640, 480


@dataclass(frozen=True)
class SensorModel:
    """What the calibration folder does not say about a sensor, with where each figure comes from."""

    name: str
    pixmm: float  # mm per pixel at 640x480
    screening_mm: float  # the gel layer's screening length (gel.py), fitted on the pack's presses (README)
    # whether the calibration's zero-slope bin is the change of a flat gel in contact (module docstring): it is
    # on the lab GelSight (its 48 presses' centres show it); the Mini's is not what its own presses show (README)
    contact_change: bool


SENSORS: dict[str, SensorModel] = {
    # 0.0295 mm/px: taxim's params.json for this sensor; it also fits the 48 presses of its 4 mm ball (README)
    "gelsight": SensorModel("gelsight", 0.0295, 1.62, True),
    # 0.0634 mm/px at 320x240 in GelSight's own SDK configuration for the Mini (gs_sdk): 0.0317 at 640x480;
    # taxim's params.json for the Mini repeats the lab sensor's 0.0295
    "gelsight_mini": SensorModel("gelsight_mini", 0.0317, 0.7, False),
}
DEFAULT_SENSOR = "gelsight"
DEFAULT_PIXMM = SENSORS[DEFAULT_SENSOR].pixmm


def sensor_model(sensor: str) -> SensorModel:
    if sensor not in SENSORS:
        raise ValueError(f"unknown GelSight model {sensor!r}; expected one of {', '.join(SENSORS)}")
    return SENSORS[sensor]


def taxim_calib_dir(sensor: str = DEFAULT_SENSOR) -> Path | None:
    from clothcli.sim.taxim_packs import calib_dir

    return calib_dir(sensor)


@dataclass(frozen=True)
class Calibration:
    source: str  # "taxim" (real data) or "analytic"
    background_rgb: np.ndarray  # (480, 640, 3) float32, 0..255, the no-contact frame
    dome_mm: np.ndarray  # (480, 640) float32, elastomer surface relative to its top (<= 0)
    pixmm: float
    poly: np.ndarray | None  # (bins*bins, 6, 3) float32, RGB, or None for the analytic model
    bins: int
    sensor: str = DEFAULT_SENSOR
    screening_mm: float = SENSORS[DEFAULT_SENSOR].screening_mm
    contact_change: bool = False  # the zero-slope bin is drawn where the gel touches the object (SensorModel)


@lru_cache(maxsize=4)
def load_calibration(sensor: str = DEFAULT_SENSOR) -> Calibration:
    """`sensor`'s real calibration from the installed taxim package, else the analytic model."""
    model = sensor_model(sensor)
    folder = taxim_calib_dir(sensor)
    if folder is None:
        return analytic_calibration(model)
    poly = np.load(folder / "polycalib.npz")
    bins = int(poly["bins"])
    # the file's channel names are swapped with respect to RGB (its frames are stored BGR)
    table = np.stack([poly["grad_b"], poly["grad_g"], poly["grad_r"]], axis=-1).astype(np.float32)
    with np.load(folder / "dataPack.npz", allow_pickle=False) as pack:
        f0_rgb = pack["f0"][..., ::-1].astype(np.float32)
    dome_px = np.load(folder / "gelmap.npy").astype(np.float32)
    dome_mm = (dome_px - dome_px.max()) * model.pixmm
    return Calibration("taxim", f0_rgb, dome_mm.astype(np.float32), model.pixmm, table.reshape(bins * bins, 6, 3),
                       bins, model.name, model.screening_mm, model.contact_change)


def analytic_calibration(model: SensorModel = SENSORS[DEFAULT_SENSOR]) -> Calibration:
    """Fallback optics: a smooth LED-lit background and a dome of the real sensor's size."""
    yy, xx = np.mgrid[0:FULL_HEIGHT, 0:FULL_WIDTH].astype(np.float32)
    u, v = (xx - FULL_WIDTH / 2) / FULL_WIDTH, (yy - FULL_HEIGHT / 2) / FULL_HEIGHT
    base = np.stack([140 + 30 * u, 133 - 25 * v, 130 - 30 * u + 20 * v], axis=-1)
    vignette = 1.0 - 0.35 * (u**2 + v**2)
    dome_mm = -1.4 * (u**2 + v**2) * 2.0
    return Calibration("analytic", (base * vignette[..., None]).astype(np.float32), dome_mm.astype(np.float32),
                       model.pixmm, None, 0, model.name, model.screening_mm)


# three coloured LEDs at 120° around the sensor, 30° elevation (GelSight's R, G, B side lights)
_LIGHTS = np.array([[math.cos(a) * math.cos(math.radians(30)), math.sin(a) * math.cos(math.radians(30)),
                     math.sin(math.radians(30))] for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)], np.float32)
_LAMBERT_GAIN = 120.0
ANALYTIC_BINS = 125
FLAT_SLOPE = 2e-3  # slopes below this change nothing (the calibration's flat bin)
SLOPE_LUT_SIZE = 2048  # gradient grid of the slope → bin look-up table
SLOPE_LUT_RANGE = 3.0  # |slope| covered (72°); steeper slopes clamp to the edge, as the calibration's last bin
TILE_PX = 32  # full-resolution pixels per tile of the per-tile colour table


def lambertian_change(d_row: np.ndarray, d_col: np.ndarray) -> np.ndarray:
    """Three-light Lambertian intensity change (…, 3) for surface slopes (the fallback optics)."""
    norm = 1.0 / np.sqrt(1.0 + d_row**2 + d_col**2)
    normals = np.stack([-d_col * norm, -d_row * norm, norm], axis=-1)
    return (_LAMBERT_GAIN * (normals @ _LIGHTS.T - _LIGHTS[:, 2])).astype(np.float32)


class OpticalModel:
    """Maps a gel indentation field to the intensity change of each pixel, at one render resolution.

    Speed (WHY the tables): the calibration gives, per slope bin, a quadratic in the pixel position. Rather
    than evaluate 18 polynomial terms per pixel, two look-ups do it: the Sobel filter writes the slopes
    straight into coordinates of a (gradient grid → bin) table read with `cv2.remap`, and a per-tile table
    holds every bin's colour change at the tile's centre (32 px tiles: mean error 0.2 levels, under the
    sensor noise), packed as 4 × int8 so one `np.take` fetches a pixel's RGB. `intensity_change_exact`
    keeps the per-pixel polynomial for checking.
    """

    def __init__(self, calibration: Calibration, width: int = FULL_WIDTH, height: int = FULL_HEIGHT):
        self.calibration, self.width, self.height = calibration, int(width), int(height)
        self.mm_per_px = calibration.pixmm * FULL_WIDTH / self.width
        size = (self.width, self.height)
        self.background_rgb = cv2.resize(calibration.background_rgb, size, interpolation=cv2.INTER_AREA)
        self.dome_mm = cv2.resize(calibration.dome_mm, size, interpolation=cv2.INTER_AREA)
        self.bins = calibration.bins if calibration.poly is not None else ANALYTIC_BINS
        self.mag_step = 0.5 * math.pi / (self.bins - 1)
        self.dir_step = 2.0 * math.pi / (self.bins - 1)
        self.flat_bin = int(math.floor(math.pi / self.dir_step))  # zero slope: magnitude 0, direction 0
        self.gel = GelLayer(self.height, self.width, self.mm_per_px, calibration.screening_mm)
        self.slope_lut = self._slope_lut()
        self.tile_offset, self.tile_centres = self._tiles()
        self.contact_rgb = self._contact_change()
        self._tables: dict[tuple[float, float, float], np.ndarray] = {}

    # ---- tables --------------------------------------------------------------------------------------
    def bin_of_slope(self, d_row: np.ndarray, d_col: np.ndarray) -> np.ndarray:
        """The calibration bin (magnitude × bins + direction) of each slope; the flat bin below FLAT_SLOPE."""
        magnitude = np.hypot(d_col, d_row)
        angle = np.arctan2(d_row, d_col)  # (-π, π]
        mag_idx = np.minimum(np.arctan(magnitude) / self.mag_step, self.bins - 1).astype(np.int32)
        dir_idx = np.minimum((angle + math.pi) / self.dir_step, self.bins - 1).astype(np.int32)
        return np.where(magnitude > FLAT_SLOPE, mag_idx * self.bins + dir_idx, self.flat_bin).astype(np.int32)

    def _slope_lut(self) -> np.ndarray:
        n, g = SLOPE_LUT_SIZE, SLOPE_LUT_RANGE
        centres = (np.arange(n, dtype=np.float64) + 0.5) * (2 * g / n) - g
        d_row, d_col = np.meshgrid(centres, centres, indexing="ij")  # lut[row = d_row cell, col = d_col cell]
        lut = self.bin_of_slope(d_row, d_col)
        # WHY: slope 0 falls on the corner of four cells whose centres are 0.7 cells off in both axes, above
        # FLAT_SLOPE: without this a flat gel would read a direction's lowest bin (1-2 levels off f0)
        lut[np.hypot(d_row, d_col) <= FLAT_SLOPE + (g / n) * math.sqrt(2.0)] = self.flat_bin
        return lut

    def _tiles(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel offset of its tile in the colour table, and the tiles' centres (full-res x, y)."""
        nx, ny = math.ceil(FULL_WIDTH / TILE_PX), math.ceil(FULL_HEIGHT / TILE_PX)
        if self.calibration.poly is None:  # the Lambertian model does not vary across the image: one tile
            return np.zeros((self.height, self.width), np.int32), np.zeros((1, 2))
        sx, sy = FULL_WIDTH / self.width, FULL_HEIGHT / self.height
        tx = np.minimum(((np.arange(self.width) + 0.5) * sx - 0.5) // TILE_PX, nx - 1).astype(np.int32)
        ty = np.minimum(((np.arange(self.height) + 0.5) * sy - 0.5) // TILE_PX, ny - 1).astype(np.int32)
        offset = (ty[:, None] * nx + tx[None, :]) * (self.bins * self.bins)
        cy, cx = np.meshgrid((np.arange(ny) + 0.5) * TILE_PX - 0.5, (np.arange(nx) + 0.5) * TILE_PX - 0.5,
                             indexing="ij")
        return offset.astype(np.int32), np.stack([cx.ravel(), cy.ravel()], axis=1)

    def _contact_change(self) -> np.ndarray | None:
        """(h, w, 3) float32: the change of a flat gel in contact at each pixel (the zero-slope bin), or None."""
        if self.calibration.poly is None or not self.calibration.contact_change:
            return None
        x = (np.arange(self.width, dtype=np.float64) + 0.5) * FULL_WIDTH / self.width - 0.5
        y = (np.arange(self.height, dtype=np.float64) + 0.5) * FULL_HEIGHT / self.height - 0.5
        xx, yy = np.meshgrid(x, y)
        features = np.stack([xx * xx, yy * yy, xx * yy, xx, yy, np.ones_like(xx)], axis=-1)
        return (features @ self.calibration.poly[self.flat_bin].astype(np.float64)).astype(np.float32)

    def bin_change(self) -> np.ndarray:
        """(tiles, bins², 3) float32: each bin's intensity change at each tile's centre."""
        b = np.arange(self.bins * self.bins)
        if self.calibration.poly is None:
            slope = np.tan(np.minimum((b // self.bins + 0.5) * self.mag_step, 1.55))
            angle = (b % self.bins + 0.5) * self.dir_step - math.pi
            change = lambertian_change(slope * np.sin(angle), slope * np.cos(angle))
            change[self.flat_bin] = 0.0
            return change[None]
        x, y = self.tile_centres[:, 0], self.tile_centres[:, 1]
        features = np.stack([x * x, y * y, x * y, x, y, np.ones_like(x)], axis=1)  # (tiles, 6)
        poly = self.calibration.poly.astype(np.float64)
        delta = poly - poly[self.flat_bin]  # change relative to the flat gel
        return np.einsum("tk,bkc->tbc", features, delta).astype(np.float32)

    def colour_table(self, gain_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
        """(tiles × bins²,) int32: gain × change per (tile, bin), rounded to levels, packed as RGBA int8."""
        key = tuple(float(g) for g in gain_rgb)
        if key not in self._tables:
            change = self.bin_change() * np.asarray(key, np.float32)
            packed = np.zeros((*change.shape[:2], 4), np.int8)
            packed[..., :3] = np.clip(np.rint(change), -128, 127)
            self._tables[key] = packed.reshape(-1, 4).view(np.int32).ravel()
        return self._tables[key]

    # ---- per frame ---------------------------------------------------------------------------------
    def gel_surface(self, indentation_mm: np.ndarray) -> np.ndarray:
        """The elastomer's displacement for an object's penetration: the contact solution of `gel.py`."""
        return self.gel.surface(indentation_mm)

    @staticmethod
    def in_contact(indentation_mm: np.ndarray, surface_mm: np.ndarray) -> np.ndarray:
        """Where the gel touches the object: the surface is the object's own there (`GelLayer.surface`)."""
        return (indentation_mm > 0.0) & (indentation_mm >= surface_mm)

    def add_contact_change(self, out: np.ndarray, contact: np.ndarray, r0: int = 0,
                           contact_rgb: np.ndarray | None = None) -> None:
        """Add, in place, the flat-in-contact change (`contact_rgb`, by default this calibration's) where
        `contact`; `out` and `contact` hold rows r0… of the frame."""
        contact_rgb = self.contact_rgb if contact_rgb is None else contact_rgb
        if contact_rgb is None:
            return
        n = out.shape[0]
        cv2.add(out, contact_rgb[r0:r0 + n], dst=out, mask=np.ascontiguousarray(contact).view(np.uint8))

    def slopes(self, surface_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface slope (dimensionless) along image rows and columns, central differences."""
        k = 1.0 / (8.0 * self.mm_per_px)
        d_col = cv2.Sobel(surface_mm, cv2.CV_32F, 1, 0, ksize=3, scale=k)
        d_row = cv2.Sobel(surface_mm, cv2.CV_32F, 0, 1, ksize=3, scale=k)
        return d_row, d_col

    def active_rows(self, surface_mm: np.ndarray) -> tuple[int, int]:
        """Rows [r0, r1) where the gel is displaced; elsewhere the frame is the background."""
        rows = np.flatnonzero(surface_mm.max(axis=1) > 1e-4)
        if rows.size == 0:
            return 0, 0
        return max(int(rows[0]) - 2, 0), min(int(rows[-1]) + 3, surface_mm.shape[0])

    def packed_change(self, surface_mm: np.ndarray, rows: tuple[int, int], table: np.ndarray) -> np.ndarray:
        """(r1 - r0, w, 4) int8 RGBA intensity change of the rows, from the two look-ups.

        The result lives in a scratch buffer that the next call overwrites (frames are made one at a time).
        """
        r0, r1 = rows
        n = r1 - r0
        lo, hi = max(r0 - 1, 0), min(r1 + 1, surface_mm.shape[0])  # one row more each side for the filter
        scratch = self._scratch()
        step = 2.0 * SLOPE_LUT_RANGE / SLOPE_LUT_SIZE
        k = 1.0 / (8.0 * self.mm_per_px * step)  # Sobel → slope → table coordinate, in one filter
        centre = SLOPE_LUT_RANGE / step - 0.5
        band = surface_mm[lo:hi]
        map_col, map_row = scratch["map_col"][:hi - lo], scratch["map_row"][:hi - lo]
        cv2.Sobel(band, cv2.CV_32F, 1, 0, dst=map_col, ksize=3, scale=k, delta=centre)
        cv2.Sobel(band, cv2.CV_32F, 0, 1, dst=map_row, ksize=3, scale=k, delta=centre)
        top = r0 - lo
        bins = scratch["bins"][:n]
        cv2.remap(self.slope_lut, map_col[top:top + n], map_row[top:top + n], cv2.INTER_NEAREST, dst=bins,
                  borderMode=cv2.BORDER_REPLICATE)
        np.add(bins, self.tile_offset[r0:r1], out=bins)
        packed = scratch["packed"][:n]
        np.take(table, bins, out=packed)
        return packed.view(np.int8).reshape(n, self.width, 4)

    def _scratch(self) -> dict[str, np.ndarray]:
        if not hasattr(self, "_buffers"):
            shape = (self.height, self.width)
            self._buffers = {"map_col": np.empty(shape, np.float32), "map_row": np.empty(shape, np.float32),
                             "bins": np.empty(shape, np.int32), "packed": np.empty(shape, np.int32),
                             "change": np.empty((*shape, 3), np.int8), "lit": np.empty((*shape, 3), np.float32)}
        return self._buffers

    def intensity_change(self, indentation_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(h, w, 3) float32 intensity change (0..255 units) that the indentation causes, and the gel surface."""
        indentation_mm = indentation_mm.astype(np.float32, copy=False)
        surface = self.gel_surface(indentation_mm)
        return self.intensity_change_of_surface(surface, self.in_contact(indentation_mm, surface)), surface

    def intensity_change_of_surface(self, surface_mm: np.ndarray, contact: np.ndarray | None = None) -> np.ndarray:
        """(h, w, 3) float32 intensity change of a gel surface (its displacement, mm), touching the object
        where `contact` (None: nowhere)."""
        out = np.zeros((self.height, self.width, 3), np.float32)
        rows = self.active_rows(surface_mm)
        if rows[1] > rows[0]:
            out[rows[0]:rows[1]] = self.packed_change(surface_mm, rows, self.colour_table())[..., :3]
        if contact is not None:
            self.add_contact_change(out, contact)
        return out

    def intensity_change_exact(self, indentation_mm: np.ndarray) -> np.ndarray:
        """The same change from the per-pixel polynomial (slow; for checking the tables)."""
        indentation_mm = indentation_mm.astype(np.float32, copy=False)
        surface = self.gel_surface(indentation_mm)
        d_row, d_col = self.slopes(surface)
        if self.calibration.poly is None:
            return np.where((np.hypot(d_row, d_col) > FLAT_SLOPE)[..., None], lambertian_change(d_row, d_col), 0.0)
        b = self.bin_of_slope(d_row, d_col).ravel()
        yy, xx = np.mgrid[0:self.height, 0:self.width].astype(np.float64)
        x = (xx.ravel() + 0.5) * FULL_WIDTH / self.width - 0.5
        y = (yy.ravel() + 0.5) * FULL_HEIGHT / self.height - 0.5
        features = np.stack([x * x, y * y, x * y, x, y, np.ones_like(x)], axis=1)
        poly = self.calibration.poly.astype(np.float64)
        value = np.einsum("nk,nkc->nc", features, poly[b] - poly[self.flat_bin])
        if self.calibration.contact_change:  # the zero-slope bin back where the gel touches the object
            contact = self.in_contact(indentation_mm, surface).ravel()[:, None]
            value += np.einsum("nk,kc->nc", features, poly[self.flat_bin]) * contact
        return value.reshape(self.height, self.width, 3).astype(np.float32)
