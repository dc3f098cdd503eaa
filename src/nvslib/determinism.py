"""Bit-for-bit reproducibility across processes and thread counts."""

import sys

from threadpoolctl import ThreadpoolController

_controller: list = [None, -1]  # the controller of the libraries loaded so far, and len(sys.modules) when it was made


def fixed_threads():
    """Run numeric libraries (BLAS, LAPACK, OpenMP) on one thread inside the ``with`` block.

    Their reductions sum in an order that depends on the thread count; the grid
    runs in worker processes with other thread counts than the main process and
    must still give identical bits. Finding the loaded libraries takes
    threadpoolctl about 6 ms, so the controller is kept and made again only when
    a module was imported since (a new extension module is how a BLAS or OpenMP
    library arrives).
    """
    if _controller[0] is None or _controller[1] != len(sys.modules):
        _controller[:] = [ThreadpoolController(), len(sys.modules)]
    return _controller[0].limit(limits=1)
