"""A stored map as a PNG picture (map_saver's shades, top row first)."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from service.core import GridMap

FREE, OCCUPIED, UNKNOWN = 254, 0, 205
"""Grey levels of free, obstacle and unknown cells, as ROS ``map_saver`` writes them."""


def map_png(grid: GridMap) -> bytes:
    """Free cells white, obstacles black, unknown grey, other occupancies shaded in between."""
    data = grid.data.astype(np.int16)
    shade = np.clip(FREE - (data * FREE) // max(grid.occupied_thresh, 1), OCCUPIED, FREE)
    shade[grid.occupied] = OCCUPIED
    shade[data < 0] = UNKNOWN
    buf = io.BytesIO()
    Image.fromarray(shade[::-1].astype(np.uint8), mode="L").save(buf, format="PNG",
                                                                 compress_level=1)
    return buf.getvalue()
