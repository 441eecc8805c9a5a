#!/usr/bin/env bash
# The heap DEM results shipped in data/dem/, each folder made by one command below, run from the
# repository root after `bash scripts/setup.sh`. Rerunning a command resumes it.
# Box: width 5 d (the paper: 20 d), initial fill 0.5 L + 4 d high, refill over the first 10 d.
set -euo pipefail
cd "$(dirname "$0")/../.."
gf=.venv/bin/granflow

# Box-length study at Q = 2000 grains/s (400 grains/(s d)); L = 45 d comes from heap-rates below.
$gf dem heap --lengths 30 60 --rates 2000 --out data/dem/heap-lengths --workers 1
# Flow rates at L = 45 d.
$gf dem heap --lengths 45 --rates 1000 2000 4000 6000 --out data/dem/heap-rates --workers 1

# The shipped results were analysed again from the runs' dumps after the analysis settled (a fresh run of
# the commands above analyses the same way); to redo only the analysis of finished runs:
#   $gf dem heap --lengths 30 60 --rates 2000 --out data/dem/heap-lengths --reanalyse
#   $gf dem heap --lengths 45 --rates 1000 2000 4000 6000 --out data/dem/heap-rates --reanalyse
