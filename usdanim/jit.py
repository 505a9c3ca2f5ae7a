"""The decorator of the small compiled helpers that the compiled loops call once per cell, key or point.

numba counts references to every array a compiled function is handed (an atomic increment on the way in, a
decrement on the way out), and where one compiled function calls another that calls a third its pruning pass
leaves those counts in the caller's loop (numba issue #2345); ``inline="always"`` keeps them too. A helper that
only reads and writes the arrays it is given, allocating none, needs no counts: compiled without numba's runtime
(``_nrt=False``, as numba's own mergesort and string helpers are; constraints.txt pins numba) it has none, and runs
as fast as the same code written out in the loop. The frames' walk over the instance map's tiles
(``voxel_owners._seen_along``) took 0.116-0.121 s over a living room's 236 frames with its helpers inlined by numba,
0.084-0.088 s with them compiled so (0.16-0.17 against 0.12-0.13 s with the caches swept before each frame, as the
TSDF sweeps them in the build); the same output. ``frame_tests.seen_free`` over a bedroom's proxies: 0.065 against
0.059 s. ``facing_pairs``' helpers keep ``inline="always"``: their loop was no faster so (0.290 against 0.297 s).
"""

from __future__ import annotations

import numba

#: for a helper that allocates nothing (no array made, sliced into a copy or returned)
leaf = numba.njit(cache=True, nogil=True, _nrt=False)
