# Workflow-specific profile. The Makefile passes it (`--workflow-profile workflow/profiles/default`):
# Snakemake finds it by itself only next to a Snakefile in workflow/, and ours is at the top level.
# Direct calls: `snakemake --workflow-profile workflow/profiles/default ...`.
# Cluster users: add a profile such as workflow/profiles/slurm/config.yaml with `executor: slurm`
# and resources per rule, and pass it instead.
cores: 2
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
