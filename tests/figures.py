"""What a test asks of a figure a command wrote: a PNG that decodes, of a readable size, with
something drawn on it (not a blank or a single-colour canvas)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def assert_drawn(path: Path, *, min_px: int = 300, min_ink: float = 0.01) -> None:
    """``path`` is a PNG at least ``min_px`` wide and high, whose pixels that differ from its
    background (its most common colour) cover at least ``min_ink`` of it, in more than two
    colours (axes and a curve, at least)."""
    from matplotlib.image import imread

    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    image = imread(path)
    assert image.ndim == 3 and min(image.shape[:2]) >= min_px, (path.name, image.shape)
    pixels = (np.round(image[..., :3] * 255)).astype(np.uint8).reshape(-1, 3)
    colours, counts = np.unique(pixels, axis=0, return_counts=True)
    ink = 1 - counts.max() / pixels.shape[0]
    assert ink >= min_ink, f"{path.name}: {ink:.2%} of it drawn"
    assert colours.shape[0] > 2, f"{path.name}: {colours.shape[0]} colours"


def recorded_paths(path: Path) -> set[str]:
    """The entity paths a rerun recording holds, read back with rerun's own reader."""
    import rerun.chunk as rc

    return {str(chunk.entity_path) for chunk in rc.RrdReader(str(path)).stream().to_chunks()}
