"""A real check of a PNG file: it is one, it decodes, its size, and something is drawn on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def check_png(
    path: str | Path,
    size_px: tuple[float, float] | None = None,
    rel_tol: float = 0.05,
    min_ink: float = 0.05,
    min_colour: float = 0.003,
    min_hues: int = 3,
) -> np.ndarray:
    """Assert ``path`` is a drawn PNG; returns its pixels, ``(height, width, channels)`` in 0..1.

    ``size_px``: the expected ``(width, height)`` in pixels, within ``rel_tol``.
    ``min_ink``: the least fraction of pixels that are not white;
    ``min_colour``: of pixels in colour (not white, grey or black: what the
    data is drawn in), of at least ``min_hues`` distinct colours. An empty
    set of axes, titles and labels only, fails the last two.
    """
    import matplotlib.image

    path = Path(path)
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE), f"{path.name}: not a PNG file"
    img = matplotlib.image.imread(path, format="png")
    assert img.ndim == 3 and img.shape[2] in (3, 4), f"{path.name}: shape {img.shape}"
    h, w = img.shape[:2]
    if size_px is not None:
        ew, eh = size_px
        assert abs(w - ew) <= rel_tol * ew and abs(h - eh) <= rel_tol * eh, (
            f"{path.name}: {w} x {h} pixels, expected about {ew:.0f} x {eh:.0f}"
        )
    rgb = np.round(np.asarray(img[..., :3], dtype=np.float64) * 255).astype(np.int64).reshape(-1, 3)
    ink = float(np.mean(np.any(rgb < 250, axis=1)))
    assert ink >= min_ink, f"{path.name}: only {ink:.1%} of the pixels are not white (blank?)"
    saturated = rgb.max(axis=1) - rgb.min(axis=1) > 60
    colour = float(np.mean(saturated))
    assert colour >= min_colour, f"{path.name}: only {colour:.2%} of the pixels are in colour (no data drawn?)"
    hues = len(np.unique(rgb[saturated] // 32, axis=0))
    assert hues >= min_hues, f"{path.name}: {hues} distinct colours, expected at least {min_hues}"
    return img
