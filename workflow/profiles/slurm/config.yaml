# A SLURM cluster through snakemake-executor-plugin-slurm: every job is an sbatch job whose
# threads, mem_mb and runtime come from the rule (sized from measurements, see the README).
# Change the partition and account here or on the command line:
#   --default-resources slurm_partition=NAME slurm_account=NAME
executor: slurm
jobs: 64
latency-wait: 60
retries: 1
keep-going: true
rerun-incomplete: true
printshellcmds: false
default-resources:
  mem_mb: 2000
  runtime: 30
  slurm_partition: ""
