#!/usr/bin/env bash
# The inclined-plane DEM results shipped in data/dem/, each folder made by one command below, run from
# the repository root after `bash scripts/setup.sh` (2 cores: about 15 min for the campaign and 15 min
# for the checks). Rerunning a command resumes it; delete a folder to redo it.
set -euo pipefail
cd "$(dirname "$0")/../.."
gf=.venv/bin/granflow

# Main campaign: theta_stop(R), 6 thicknesses x 2 seeds, footprint 20 d x 10 d.
$gf dem plane --R 2 4 6 10 14 20 --seeds 1 2 --out data/dem/plane-20x10 --workers 2 --flow-angle 30 --precision 0.5

# Protocol checks at R = 6, seed 1 (compare with R6-s1 of the campaign): each changes one knob.
$gf dem plane --R 6 --seeds 1 --out data/dem/checks/dwell-0.5 --workers 2 --flow-angle 30 --precision 0.5 --dwell 0.5
$gf dem plane --R 6 --seeds 1 --out data/dem/checks/dwell-2 --workers 2 --flow-angle 30 --precision 0.5 --dwell 2
$gf dem plane --R 6 --seeds 1 --out data/dem/checks/precision-0.25 --workers 2 --flow-angle 30 --precision 0.25
# Footprint: 40 d x 20 d, four times the area.
$gf dem plane --R 6 --seeds 1 --out data/dem/checks/footprint-40x20 --workers 2 --flow-angle 30 --precision 0.5 --length 40 --width 20
