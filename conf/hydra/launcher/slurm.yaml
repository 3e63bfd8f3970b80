# One Slurm array task per job (pip install -e ".[slurm]" for hydra-submitit-launcher).
# A job that times out or is pre-empted is requeued (max_num_timeout) and resumes from its own folder,
# because train.py continues from the checkpoint it finds there.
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
max_num_timeout: 5       # requeues after a timeout or pre-emption
