#!/usr/bin/env bash
# Slurm job array for `skelfuse @COMMAND@`: @RECORDINGS@ recordings, one per array task.
# Submit from a login node with `bash THIS_FILE`. Slurm passes the submitting shell's
# environment to the jobs (ORT_DYLIB_PATH included for --runtime ort). Set SKELFUSE to use
# another binary path. A task whose recording already has its output does nothing, so
# resubmitting after a failure redoes only what is missing.
#SBATCH --job-name=skelfuse-@COMMAND@
#SBATCH --output=@OUT@/slurm/%x-%A_%a.out
#SBATCH --chdir=@CWD@
@SBATCH_OPTIONS@set -euo pipefail
SKELFUSE=${SKELFUSE:-@EXE_Q@}
case "${1:-submit}" in
  submit)
    mkdir -p @OUT_Q@/slurm
    self=$(readlink -f "$0")
    array=$(sbatch --parsable --array=0-@LAST@ "$self" task)
    echo "submitted job array $array (@RECORDINGS@ recordings)"
    ;;
  task)
    exec "$SKELFUSE" @COMMAND@ --videos @VIDEOS_Q@ --out @OUT_Q@ --only "$SLURM_ARRAY_TASK_ID" --quiet@OPTIONS@
    ;;
  *)
    echo "usage: bash $0 [submit]" >&2; exit 2
    ;;
esac
