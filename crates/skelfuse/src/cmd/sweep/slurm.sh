#!/usr/bin/env bash
# Slurm job array for the skelfuse sweep '@NAME@': @RUNS@ runs, one per array task, then the report.
# Submit from a login node with `bash THIS_FILE`. Slurm passes the submitting shell's
# environment to the jobs (libtorch's LD_LIBRARY_PATH included: submit from `scripts/dev bash
# THIS_FILE` or a shell that can run skelfuse). Set SKELFUSE to use another binary path.
# A task skips a finished run and resumes an interrupted one, so resubmitting is safe.
#SBATCH --job-name=skelfuse-@NAME@
#SBATCH --output=@OUT@/slurm/%x-%A_%a.out
#SBATCH --chdir=@CWD@
@SBATCH_OPTIONS@set -euo pipefail
SKELFUSE=${SKELFUSE:-@EXE_Q@}
case "${1:-submit}" in
  submit)
    mkdir -p @OUT_Q@/slurm
    self=$(readlink -f "$0")
    array=$(sbatch --parsable --array=0-@LAST@ "$self" task)
    report=$(sbatch --parsable --dependency=afterany:"${array%%;*}" --job-name=skelfuse-@NAME@-report --output=@OUT_Q@/slurm/report-%j.out "$self" report)
    echo "submitted job array $array (@RUNS@ runs) and report job $report"
    ;;
  task)
    exec "$SKELFUSE" sweep --config @CONFIG_Q@@DATA@ --out @OUT_Q@ --only "$SLURM_ARRAY_TASK_ID"
    ;;
  report)
    exec "$SKELFUSE" report --runs @OUT_Q@/runs --out @OUT_Q@/report
    ;;
  *)
    echo "usage: bash $0 [submit]" >&2; exit 2
    ;;
esac
