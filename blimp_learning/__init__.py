"""Online multi-task GP learning of a blimp's vertical dynamics (numpy core, thin ROS shell)."""
import os
import sys

__version__ = '0.1.0'

# One BLAS thread unless the user chose otherwise. Measured on this 2-core machine under load:
# a 100-point MOGP fit took 8-85 s with OpenBLAS's two threads and 0.86 s with one. The GP's
# matrices (a few hundred rows) are too small for threads to pay, and a robot's CPU is shared
# with the executor. The variables work when set before numpy loads; threadpoolctl after.
BLAS_THREADS = os.environ.get('BLIMP_BLAS_THREADS', '1')
if 'OPENBLAS_NUM_THREADS' not in os.environ and 'OMP_NUM_THREADS' not in os.environ:
    for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ[_name] = BLAS_THREADS
    if 'numpy' in sys.modules:
        from threadpoolctl import threadpool_limits
        threadpool_limits(int(BLAS_THREADS), user_api='blas')
