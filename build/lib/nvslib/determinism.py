"""Bit-for-bit reproducibility across processes and thread counts."""

from threadpoolctl import threadpool_limits


def fixed_threads():
    """Run numeric libraries (BLAS, LAPACK, OpenMP) on one thread inside the ``with`` block.

    Their reductions sum in an order that depends on the thread count; the grid
    runs in worker processes with other thread counts than the main process and
    must still give identical bits.
    """
    return threadpool_limits(limits=1)
