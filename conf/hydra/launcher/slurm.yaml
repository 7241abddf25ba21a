# Run the jobs of a multirun on a Slurm cluster through submitit (one job per run).
# Set partition / account for your cluster; preempted jobs are requeued and resume from their
# checkpoint (the sweep sets resume=true).
defaults:
  - submitit_slurm

timeout_min: 720
cpus_per_task: 4
tasks_per_node: 1
mem_gb: 16
nodes: 1
gpus_per_node: 0
partition: null
additional_parameters: {}
array_parallelism: 64
max_num_timeout: 3
