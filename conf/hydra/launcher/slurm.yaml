# One Slurm array task per job (pip install -e ".[slurm]" for hydra-submitit-launcher).
# Time limit: Slurm sends SIGUSR2 signal_delay_s before the limit; train.py checkpoints at the next env step
# and hands over to submitit, which requeues the job (at most max_num_timeout times).
# Pre-emption / `scontrol requeue`: Slurm sends SIGTERM; train.py checkpoints and exits, Slurm requeues it.
# Either way the job starts again in the same folder and train.py resumes from the checkpoint there
# (tested on a single-node Slurm 22.05 cluster: tests/test_slurm.py, docs/slurm.md).
defaults:
  - submitit_slurm

partition: null          # your cluster's partition (null: the cluster default)
account: null            # billing account, if your cluster needs one
qos: null                # quality of service, if your cluster uses it
timeout_min: 240         # wall time per job; longer studies requeue and resume
cpus_per_task: 2         # one core per job is enough for small S; give more with train.threads
mem_gb: 8                # a job with S=100 replicas of 10 agents needs about 4 GB
tasks_per_node: 1
nodes: 1
array_parallelism: 256   # jobs running at once
max_num_timeout: 5       # requeues after reaching the time limit (pre-emptions are requeued by Slurm and not counted)
signal_delay_s: 120      # SIGUSR2 this many seconds before the time limit: time to finish a step and write a checkpoint
additional_parameters:   # more sbatch options, as {option: value}
  requeue: true          # --requeue: where a site sets JobRequeue=0, Slurm would refuse to requeue the job at all
