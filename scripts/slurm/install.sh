#!/usr/bin/env bash
# Installs what the Slurm end-to-end test needs: Debian's slurm-wlm (slurmctld,
# slurmd, sbatch, squeue, scontrol) and munge. Skips what is present.
set -euo pipefail
need=()
for tool in sbatch slurmctld slurmd; do
  command -v "$tool" >/dev/null 2>&1 || { need+=(slurm-wlm); break; }
done
command -v munged >/dev/null 2>&1 || need+=(munge)
if [ ${#need[@]} -eq 0 ]; then
  echo "slurm: slurm-wlm and munge present"
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "slurm: ${need[*]} missing and not root: install them with apt-get (Debian)" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${need[@]}"
