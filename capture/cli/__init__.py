"""The ``armcal`` command line (:mod:`armcal.capture.cli.app`).

Every armcal command runs BLAS on one thread: its matrices are small or tall and thin, and its
parallel work (detection, bootstrap) runs in worker processes. Set here, before numpy, scipy or
OpenCV load their OpenBLAS copies, so that no BLAS thread pool is ever started (three pools of
threads that spin after every call cost 0.2 s of CPU per command and, re-created after each
fork of a worker pool, slowed the solve that followed by 15 %; docs/design.md, "Start-up
cost"). A value the user set is kept.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
