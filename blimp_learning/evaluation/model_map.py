"""The model map: where the learned model is still unsure, as an RGB image (README "Watching it learn").

Over the (h, ḣ) box at the current target's action a*, the posterior standard deviation of the
next ḣ the model predicts, divided by its prior standard deviation (or by the noise's, where the
fitted prior is below it: ``relative_std``): 1 where nothing has been learned, towards 0 where the
blimp has flown (the floor is set by how much of ḣ's prior variance the sensor noise is). The
same function draws the learner's ``blimp/learner/model_map`` topic and the demo's PNG, with
numpy alone (no matplotlib: its import costs more than a cycle).

The image, ``size`` rows by ``size + BAR`` columns, rgb8:

- the map: rows are h from the top of the box (row 0) to its bottom, columns ḣ from the box's
  lowest (column 0) to its highest; colours from VIRIDIS, dark purple = 0, yellow = 1;
- white dots: the active set's states; a red ring with a cross: the target (h*, ḣ*);
- hatched (every other diagonal pair of pixels darkened): the cells outside a viable set, when
  one is given (a boolean grid over the same box, rows and columns as the map's);
- on the right, after a dark gap, the colour bar: 0 at the bottom, 1 at the top, white ticks at
  0.25, 0.5 and 0.75.

The standard deviation is evaluated on a GRID × GRID lattice of cell centres and interpolated
bilinearly to the pixels. The length scales are at least 0.3 of each box side (``length_floor``),
so 8 cells (0.4 of the shortest length scale apart) draw the map of a 300 s flight as 12 and 24
do, and the GP's prediction, O(P²) per point on the exact posterior, is most of the map's cost
(bench/bench_model_map.py, on a loaded machine: 12 cells 15 ms per cycle while the posterior is
exact, 8 cells 5-9 ms).
"""
import zlib
from functools import lru_cache
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np

GRID = 8           # cells per side at which the std is evaluated
# Cells per side of the viable set drawn. A lattice is 3 GP predictions of each cell, at every new a*
# (every 2-3 cycles while the posterior is exact): 8 x 8 put the mean map in that phase at 6.0 ms CPU,
# 6 x 6 at 5.3 (bench_model_map.py, 80 s, load 5); 24 x 24 cost the node 20-50 ms.
VIABLE_GRID = 6
VIABLE_EVERY = 4   # maps (cycles) a viable lattice is drawn on while a* stays (``ViableLattice``)
BAR = 12           # columns of the gap (4) and colour bar (8) right of the map
GAP = 4
OUTPUT = 1         # the model output mapped: the next ḣ
BACKGROUND = np.array([24, 24, 24], dtype=np.uint8)
POINT_COLOUR = np.array([255, 255, 255], dtype=np.uint8)
TARGET_COLOUR = np.array([255, 32, 32], dtype=np.uint8)
TICKS = (0.25, 0.5, 0.75)
HATCH_SHADE = 0.35   # the brightness left to a hatched pixel outside the viable set

# matplotlib's viridis at 17 evenly spaced values; linear between them it is within 6/255 of it.
_VIRIDIS_ANCHORS = np.array([
    [68, 1, 84], [72, 24, 106], [71, 45, 123], [66, 64, 134], [59, 82, 139], [51, 99, 141],
    [44, 114, 142], [38, 130, 142], [33, 145, 140], [31, 160, 136], [40, 174, 128], [63, 188, 115],
    [94, 201, 98], [132, 212, 75], [173, 220, 48], [216, 226, 25], [253, 231, 37]], dtype=float)
#: The colour map: 256 rgb8 colours, entry k for the value k / 255.
VIRIDIS = np.stack([np.interp(np.linspace(0, 1, 256), np.linspace(0, 1, len(_VIRIDIS_ANCHORS)),
                              _VIRIDIS_ANCHORS[:, k]) for k in range(3)], axis=1).round().astype(np.uint8)


def image_shape(size: int) -> Tuple[int, int, int]:
    """(rows, columns, 3) of a model map of ``size`` pixels per side of the box."""
    return size, size + BAR, 3


#: VIRIDIS, then each of its colours hatched (darkened to HATCH_SHADE): one lookup draws the map.
_SHADED = np.vstack([VIRIDIS, (VIRIDIS * HATCH_SHADE).astype(np.uint8)])


def _index(values: np.ndarray) -> np.ndarray:
    """VIRIDIS's entry (intp, same shape) of each value in [0, 1] (clipped; NaN is 1)."""
    v = np.clip(np.asarray(values, dtype=float), 0.0, 1.0)
    return (np.where(np.isnan(v), 1.0, v) * 255 + 0.5).astype(np.intp)


def colour(values: np.ndarray) -> np.ndarray:
    """rgb8 colours (..., 3) of values in [0, 1] (clipped; NaN is drawn as 1, nothing known)."""
    return np.take(VIRIDIS, _index(values), axis=0)


def values_of(rgb: np.ndarray, tolerance: float = 8.0) -> np.ndarray:
    """The map's values (rows, size) read back from a model map image: the inverse of ``colour``.

    Each pixel is given the value of the nearest colour of VIRIDIS; a pixel farther than
    ``tolerance`` (rgb8 units) from every one of them (a marker, a hatched cell) is NaN.
    """
    rows, cols, _ = rgb.shape
    px = rgb[:, :cols - BAR].reshape(-1, 3).astype(float)
    lut = VIRIDIS.astype(float)
    d2 = (px ** 2).sum(1)[:, None] - 2 * px @ lut.T + (lut ** 2).sum(1)[None]
    k = np.argmin(d2, axis=1)
    v = k / 255.0
    v[np.sqrt(np.maximum(d2[np.arange(k.size), k], 0.0)) > tolerance] = np.nan
    return v.reshape(rows, cols - BAR)


def pixel_of(lo, hi, size: int, h, hdot) -> Tuple[np.ndarray, np.ndarray]:
    """(row, column) float pixel coordinates of states (h, ḣ) in a map of the box lo..hi ([h, ḣ, ...])."""
    row = (hi[0] - np.asarray(h, dtype=float)) / (hi[0] - lo[0]) * size - 0.5
    col = (np.asarray(hdot, dtype=float) - lo[1]) / (hi[1] - lo[1]) * size - 0.5
    return row, col


def grid_states(lo, hi, n: Optional[int] = None) -> np.ndarray:
    """The (n·n, 2) cell centres [h, ḣ] of the lattice (n: GRID); rows h from the top, columns ḣ up."""
    n = GRID if n is None else n
    h = hi[0] - (np.arange(n) + 0.5) / n * (hi[0] - lo[0])
    hdot = lo[1] + (np.arange(n) + 0.5) / n * (hi[1] - lo[1])
    H, HD = np.meshgrid(h, hdot, indexing='ij')
    return np.column_stack([H.ravel(), HD.ravel()])


def relative_std(gp, model_inputs, lo, hi, a_star, n: Optional[int] = None,
                 output: int = OUTPUT) -> Tuple[np.ndarray, float]:
    """((n, n) posterior std of ``output`` over the lattice at action a* ÷ its scale, the scale).

    ``gp`` is the fitted MOGP, ``model_inputs`` maps state-actions [s, a] to its inputs (the
    learner's, which holds a_prev = a). The scale is the output's prior std sqrt(v² + w²) (§5: the
    latent prior variance), or its noise std σ where that is larger, in the output's units. A
    residual whose amplitude the fit puts below the noise is known as far as the sensor can
    tell: measured (test_closed_loop's flight, seed 3), ḣ's residual over the nominal model was
    a constant for 70 s, which the standardisation's mean holds, and its fitted amplitude 3e-6 m/s
    against σ = 0.028 m/s; divided by the prior, that model (var 7e-12) read 1, nothing learned,
    over the whole box.
    """
    n = GRID if n is None else n
    S = grid_states(lo, hi, n)
    X = np.hstack([S, np.broadcast_to(np.ravel(a_star), (S.shape[0], np.size(a_star)))])
    var = gp.predict_var(model_inputs(X), output)
    p = gp.params
    scale = max(float(np.sqrt(p['v'][output] ** 2 + p['w'][output] ** 2)), float(p['noise'][output]))
    return np.sqrt(var).reshape(n, n) / scale, scale


@lru_cache(maxsize=8)
def _interpolation(n: int, size: int) -> np.ndarray:
    """(size, n): linear interpolation from n cell centres to size pixel centres, clamped at the edges."""
    p = np.clip((np.arange(size) + 0.5) / size * n - 0.5, 0, n - 1)
    i0 = np.minimum(p.astype(np.intp), n - 1)
    W = np.zeros((size, n))
    np.add.at(W, (np.arange(size), i0), 1 - (p - i0))
    np.add.at(W, (np.arange(size), np.minimum(i0 + 1, n - 1)), p - i0)
    return W


def _upsample(grid: np.ndarray, size: int) -> np.ndarray:
    """Bilinear interpolation of a (r, c) lattice of cell centres to (size, size) pixel centres."""
    return _interpolation(grid.shape[0], size) @ grid @ _interpolation(grid.shape[1], size).T


@lru_cache(maxsize=4)
def _stripes(size: int) -> np.ndarray:
    """(size, size) bool: the hatched pixels, every other diagonal pair."""
    return (np.add.outer(np.arange(size), np.arange(size)) % 4) < 2


@lru_cache(maxsize=4)
def _bar(size: int) -> np.ndarray:
    """(size, BAR, 3) uint8, read-only: the gap, the colour bar (1 in the top row, 0 in the bottom), ticks."""
    bar = np.empty((size, BAR, 3), dtype=np.uint8)
    bar[:, :GAP] = BACKGROUND
    bar[:, GAP:] = colour(np.linspace(1.0, 0.0, size))[:, None]
    for tick in TICKS:
        bar[int(round((1 - tick) * (size - 1))), 1:GAP] = POINT_COLOUR
    bar.flags.writeable = False
    return bar


def _stamp(img: np.ndarray, rows, cols, offsets: np.ndarray, rgb: np.ndarray) -> None:
    """Paint ``offsets`` (k, 2) around each (row, col) centre, rounded; pixels off the map are skipped."""
    size = img.shape[0]
    r = (np.rint(np.atleast_1d(rows)).astype(np.intp)[:, None] + offsets[None, :, 0]).ravel()
    c = (np.rint(np.atleast_1d(cols)).astype(np.intp)[:, None] + offsets[None, :, 1]).ravel()
    inside = (r >= 0) & (r < size) & (c >= 0) & (c < size)
    img[r[inside], c[inside]] = rgb


@lru_cache(maxsize=16)
def _offsets(radius: float, inner: float = 0.0) -> np.ndarray:
    """(k, 2) pixel offsets within ``radius`` of a centre, and beyond ``inner`` if it is positive."""
    k = np.arange(-int(radius), int(radius) + 1)
    dr, dc = np.meshgrid(k, k, indexing='ij')
    d2 = dr ** 2 + dc ** 2
    keep = (d2 <= radius ** 2) & ((d2 > inner ** 2) if inner > 0 else True)
    return np.column_stack([dr[keep], dc[keep]])


@lru_cache(maxsize=4)
def _target_offsets(size: int) -> np.ndarray:
    """The target's marker: a ring and a cross inside it."""
    ring = max(3.0, size / 24)
    k = np.arange(-int(ring) + 1, int(ring))
    cross = np.vstack([np.column_stack([k, 0 * k]), np.column_stack([0 * k, k])])
    return np.vstack([_offsets(ring, inner=ring - max(1.0, size / 90)), cross])


def draw(values: np.ndarray, lo, hi, size: int = 128, points: Optional[np.ndarray] = None,
         target: Optional[Sequence[float]] = None, viable: Optional[np.ndarray] = None) -> np.ndarray:
    """The model map image (``image_shape(size)``, uint8) of a lattice of values in [0, 1].

    ``values`` (r, c): rows h from the top of the box lo..hi ([h, ḣ, ...]), columns ḣ from its
    lowest; ``points`` (k, >=2): states [h, ḣ, ...] drawn as dots (the active set); ``target``
    [h*, ḣ*, ...]: the ring; ``viable`` (r', c') bool on the same box: False cells are hatched.
    Points outside the box are not drawn.
    """
    if size < 16:
        raise ValueError(f'size must be at least 16 pixels, got {size}')
    img = np.empty(image_shape(size), dtype=np.uint8)
    view = img[:, :size]
    k = _index(_upsample(np.asarray(values, dtype=float), size))
    if viable is not None:   # a hatched pixel takes the shaded copy of its colour (_SHADED)
        viable = np.asarray(viable, dtype=bool)
        cells = np.arange(size)
        outside = ~viable[(cells * viable.shape[0]) // size][:, (cells * viable.shape[1]) // size]
        k += (outside & _stripes(size)) * len(VIRIDIS)
    np.take(_SHADED, k, axis=0, out=view)
    if points is not None and len(points):
        P = np.asarray(points, dtype=float)
        _stamp(view, *pixel_of(lo, hi, size, P[:, 0], P[:, 1]), _offsets(max(1.0, size / 100)), POINT_COLOUR)
    if target is not None:
        _stamp(view, *pixel_of(lo, hi, size, target[0], target[1]), _target_offsets(size), TARGET_COLOUR)
    img[:, size:] = _bar(size)
    return img


def viable_grid(learner, a_star, n: Optional[int] = None) -> np.ndarray:
    """(n, n) bool: the lattice states at which, with a*, the learner may ask for a target (online/viable).

    n: VIABLE_GRID.
    """
    from blimp_learning.online.linearise import model_predict
    from blimp_learning.online.targets import viable_mask
    n = VIABLE_GRID if n is None else n
    lo, hi = learner.lo, learner.hi
    S = grid_states(lo, hi, n)
    X = np.hstack([S, np.broadcast_to(np.ravel(a_star), (S.shape[0], np.size(a_star)))])
    predict = model_predict(learner.model, learner.fitted, learner.config)
    return viable_mask(predict, learner.config, X, lo, hi).reshape(n, n)


class ViableLattice:
    """The viable lattice the learner node hatches on its maps, ``viable_grid`` when it is due.

    Due at a new a*, else every VIABLE_EVERY maps. A lattice is several GP predictions of each
    of its cells, 10-20x the rest of a map (bench/bench_model_map.py); the viable set moves with
    the model more slowly than a cycle.
    """

    def __init__(self):
        self.grid, self.a_star, self.age = None, None, 0

    def __call__(self, learner, a_star) -> np.ndarray:
        """The (VIABLE_GRID, VIABLE_GRID) bool lattice to draw with a*."""
        a = np.ravel(a_star)
        if self.grid is None or not np.array_equal(a, self.a_star) or self.age >= VIABLE_EVERY:
            self.grid, self.a_star, self.age = viable_grid(learner, a), a.copy(), 0
        self.age += 1
        return self.grid


def model_map(learner, a_star=None, s_star=None, size: int = 128,
              viable: Optional[np.ndarray] = None) -> Tuple[np.ndarray, float]:
    """(image, the std of ḣ at 1 on its scale) of an ``OnlineLearner``'s model at x* = [s*, a*].

    Without a fitted model the map is 1 everywhere (the prior) and the scale NaN; without a
    target's action it is the middle of the action box, and no ring is drawn.
    """
    lo, hi, n = learner.lo, learner.hi, learner.n_states
    a = (lo[n:] + hi[n:]) / 2 if a_star is None else np.ravel(a_star)
    if learner.fitted:
        values, prior = relative_std(learner.model.gp, learner.model_inputs, lo, hi, a)
    else:
        values, prior = np.ones((GRID, GRID)), float('nan')
    points = np.array([tr.s for tr in learner.active]) if learner.active else None
    if viable is None:
        viable = viable_grid(learner, a)
    return draw(values, lo, hi, size, points, None if s_star is None else np.ravel(s_star), viable), prior


def png_bytes(rgb: np.ndarray) -> bytes:
    """A PNG file (8-bit RGB, no interlace) of an (rows, cols, 3) uint8 image."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    rows, cols, _ = rgb.shape

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (len(data).to_bytes(4, 'big') + kind + data
                + zlib.crc32(kind + data).to_bytes(4, 'big'))

    header = cols.to_bytes(4, 'big') + rows.to_bytes(4, 'big') + bytes([8, 2, 0, 0, 0])
    scanlines = np.hstack([np.zeros((rows, 1), np.uint8), rgb.reshape(rows, cols * 3)])   # filter 0
    return (b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', header)
            + chunk(b'IDAT', zlib.compress(scanlines.tobytes(), 9)) + chunk(b'IEND', b''))


def write_png(path, rgb: np.ndarray) -> Path:
    """Write ``png_bytes(rgb)`` to ``path``."""
    path = Path(path)
    path.write_bytes(png_bytes(rgb))
    return path
