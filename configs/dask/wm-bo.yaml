# Dask settings for workers started by hand (docs/cluster.md):
#   DASK_CONFIG=configs/dask .venv/bin/dask worker tcp://SCHEDULER-HOST:8786 ...
# The environment a nanny gives its worker process. Dask's default sets
# MALLOC_TRIM_THRESHOLD_=65536, which also freezes glibc's mmap threshold at 128 KiB, so every
# MB-sized array of an evaluation is a fresh mmap whose pages fault in again (about 14 ms of a
# 0.30 s evaluation). These are the thresholds glibc grows to in a process pool's worker; the
# thread counts are Dask's own defaults. wm_bo.evaluators.WORKER_ENVIRON is the same table
# for a local cluster (tests/test_dask.py checks that the two agree).
# The worker's statistical profiler samples its stacks every 10 ms, taking the GIL from the
# evaluation each time (about 4 % of the evaluations' time; wm_bo.evaluators.WORKER_PROFILE).
# Every Dask process wakes its event loop every 20 ms to time its own tick, every 0.5 s to
# sample the system for the dashboard, every 0.1 s to check a worker's memory: on a 2-worker
# local cluster that took 37-44 ms of CPU per evaluation beyond the evaluations' own, 25-31 ms
# at the intervals below (wm_bo.evaluators.WORKER_INTERVALS).
distributed:
  admin:
    tick:
      interval: 1s
    system-monitor:
      interval: 5s
  worker:
    profile:
      enabled: false
    memory:
      monitor-interval: 1s
  nanny:
    pre-spawn-environ:
      MALLOC_MMAP_THRESHOLD_: 33554432
      MALLOC_TRIM_THRESHOLD_: 67108864
      OMP_NUM_THREADS: 1
      MKL_NUM_THREADS: 1
      OPENBLAS_NUM_THREADS: 1
