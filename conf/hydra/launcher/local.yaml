# Parallel jobs on this machine through joblib (hydra-joblib-launcher, installed with boxpush).
# Each job pins torch to train.threads threads and re-seeds itself, so reused worker processes are safe.
defaults:
  - joblib

n_jobs: 2        # jobs at once; one per core is fastest (each job also runs its replicas vectorized)
backend: loky    # separate processes
