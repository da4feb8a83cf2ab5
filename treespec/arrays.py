"""Numbers that come from a caller: real floating or integer arrays, nothing else.

Every public entry point that takes numbers (q and Q, runtime parameters, starts,
demonstrations) converts them here, so each refuses the same things with the same
words: complex, datetime64 and timedelta64, text, bool, object and masked arrays are
refused with the argument's name and the dtype (numpy would convert most of them to
something: a complex q loses its imaginary part, text becomes numbers). A torch
tensor is read as its values (detached: the policy has no torch gradient).
"""

from __future__ import annotations

import numpy as np

from .errors import TreespecError

REAL_KINDS = "fiu"  # float, signed and unsigned integer


def real_array(value: object, what: str) -> np.ndarray:
    """``value`` as a float64 array; a TreespecError naming ``what`` and the dtype when it
    does not hold real numbers."""
    if isinstance(value, np.ma.MaskedArray) or (
            isinstance(value, list | tuple) and
            any(isinstance(v, np.ma.MaskedArray) for v in value)):
        raise TreespecError(f"{what}: a masked array; pass its values (np.ma.filled) or "
                            "leave the masked entries out")
    if type(value).__module__.partition(".")[0] == "torch" and hasattr(value, "detach"):
        value = value.detach().cpu().numpy()  # type: ignore[attr-defined]
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nested lists
        raise TreespecError(f"{what} must be real numbers (float or integer), got a ragged "
                            f"{type(value).__name__}") from None
    if arr.dtype.kind not in REAL_KINDS:
        got = f"dtype {arr.dtype}" if isinstance(value, np.ndarray | np.generic) else \
            f"{type(value).__name__} of {arr.dtype if arr.dtype.kind != 'O' else 'objects'}"
        raise TreespecError(f"{what} must be real numbers (float or integer), got {got}")
    return arr.astype(np.float64, copy=False)
