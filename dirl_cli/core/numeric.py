"""numpy pieces the hot loops share."""

from __future__ import annotations

import numpy as np

try:  # numpy's clip ufunc: one call where maximum then minimum take two, the same numbers
    from numpy._core.umath import clip as clip_ufunc  # (NaN included)
except ImportError:  # numpy < 2
    try:
        from numpy.core.umath import clip as clip_ufunc
    except ImportError:  # neither: np.clip, the same numbers at a little more cost per call
        clip_ufunc = np.clip

__all__ = ["clip_ufunc"]
