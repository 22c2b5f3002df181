"""One package per thesis chapter: configuration (the thesis's tables), experiment, figures, report.

Chapters compose :mod:`lsmarm` pieces and talk to simulators only through :mod:`lsmarm.backends`.
"""

import os

# One BLAS thread per process, set before numpy (and scipy, lazily) load their OpenBLAS libraries: a
# chapter's trials run one per core in the pool's workers, and BLAS's own threads, woken by the products a
# trial makes, spin on the cores the other trials (and, in make thesis, the command beside this one) need:
# a chapter-3 closed-loop trial spent 7 % of its CPU time in OpenBLAS's idle threads. The products are the
# same with one thread (OpenBLAS splits a product's output among its threads, not the sums that make each
# entry). An explicit OPENBLAS_NUM_THREADS is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

