"""Types of the compiled codec (``schemas/_wire.pyx``)."""

from typing import Any

import numpy as np
import numpy.typing as npt

def encode_chain(b: Any, fields: tuple[tuple[str, int], ...], extra_fno: int, extra: float) -> bytes | None: ...
def decode_values(
    payload: bytes, layout: bytes
) -> (
    tuple[
        str,
        int,
        int,
        int,
        int,
        str,
        float,
        tuple[int, ...],
        npt.NDArray[np.float64],
        list[npt.NDArray[np.uint32] | None],
    ]
    | None
): ...
def stamp(payload: bytes, layout: bytes) -> tuple[int, int] | None: ...
