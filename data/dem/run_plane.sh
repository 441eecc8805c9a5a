#!/usr/bin/env bash
# The inclined-plane DEM results shipped in data/dem/, each folder made by one command below, run from
# the repository root after `bash scripts/setup.sh` (2 cores: about 40 min for the campaign, 74 core-min
# on 2 workers, and 40 min for the checks, one run after another). Rerunning a command resumes it; delete a folder to redo it. These shipped folders hold
# one bisection at one dwell each (`--protocol bisection`, the measurement before issue 11), "stopped" on
# the translational kinetic energy alone (`--stop-energy translational`); the defaults are now `converged`
# and `total` (translational plus rotational), and a folder refuses to be resumed with another protocol or
# another stop energy.
# `bash data/dem/run_plane.sh --issue11` runs the studies of issue 11 instead (below; (1) is done).
set -euo pipefail
cd "$(dirname "$0")/../.."
gf=.venv/bin/granflow

if [[ "${1:-}" == "--issue11" ]]; then
    # Issue 11, a stop angle that converges: (1), (1b), (2), (4), (5) and (6) are done; (3) is in
    # progress. Each writes its own folder (results per run, stop_angles.csv); rerun to resume. Every run
    # here counts rotational kinetic energy in "stopped" (kpg = translational + rotational); the shipped
    # folders above counted translation only. All run at dt = 2e-5 s, which moves no theta_stop beyond the
    # bisection's precision (data/dem/dt-convergence-plane.md). The costs below are the measured wall times
    # on 2 cores with 2 workers (the sum of the runs' wall times, halved).
    dt=(--dt 2e-5)

    # (1) Observation time: one-dwell bisections at dwells 0.5, 1, 2, 4 s (the maximum extension 3 x the
    # dwell, as the converged passes scale it), R = 2, 6, 14, seeds 1 and 2, 20 d x 10 d. About 42 min.
    for pair in 0.5:1.5 1:3 2:6 4:12; do
        dwell=${pair%%:*} max_dwell=${pair##*:}
        $gf dem plane "${dt[@]}" --protocol bisection --R 2 6 14 --seeds 1 2 --workers 2 --flow-angle 30 --precision 0.5 \
            --dwell "$dwell" --max-dwell "$max_dwell" --out "data/dem/issue11/dwell-$dwell"
    done
    # (1b) The converged definition (the default protocol) on the main campaign's thicknesses: the table
    # Fig. 3 and the report take, with statistical and systematic parts. About 1 h.
    $gf dem plane "${dt[@]}" --R 2 4 6 10 14 20 --seeds 1 2 --workers 2 --flow-angle 30 --precision 0.5 \
        --longest-dwell 4 --out data/dem/issue11/converged-20x10

    # (2) The paper's descent at 1 and 0.25 deg/s, R = 2, 6, 14, seeds 1 and 2 (compare with (1b): does the
    # descent reach the converged angle as the rate falls?). About 47 min.
    for rate in 1 0.25; do
        $gf dem plane "${dt[@]}" --protocol descent --rate "$rate" --R 2 6 14 --seeds 1 2 --workers 2 --flow-angle 30 \
            --out "data/dem/issue11/descent-$rate"
    done
    # Their tables: beside the bisections, and against the rate (the limit at rate -> 0).
    $gf dem sweep data/dem/issue11/descent-1 data/dem/issue11/descent-0.25 data/dem/issue11/dwell-2 \
        data/dem/issue11/dwell-4 data/dem/issue11/converged-20x10 --out data/dem/issue11/descent
    $gf dem sweep data/dem/issue11/descent-1 data/dem/issue11/descent-0.25 --against rate \
        --out data/dem/issue11/descent-rate

    # (3) The paper's footprint, 100 d x 20 d (10 x the area), converged, R = 2, 6, 14, seeds 1 and 2.
    # From converged-20x10 (15-31 s simulated a run, 44 wall s per simulated s at R = 14 on one core),
    # 10 x the grains: about 0.5, 1 and 2-3 h a run on one core at R = 2, 6, 14, 8 core-hours in all.
    # Since 2026-12-21 a stopped run goes on after its finished probes when its command is rerun on the
    # machine that holds its run folder (`granflow dem status` says how many stages it reads back); on a
    # fresh machine it starts again, so a run that must land in one session should fit in it.
    # Measured 2026-12-21, on a machine at about half the earlier per-core pace: R = 2 seed 1, 27 min on
    # one core (13 s simulated: it converged at 2 s); R = 14 on 2 ranks, 11.6 ms a step while settling,
    # so 2.4-3.7 h a run there (half on the earlier machine). Run R = 14 at a session's start, alone on
    # its 2 ranks, and commit each result as it lands. Done: R = 2 (seeds 1 and 2), R = 6 seed 1.
    # 2026-12-24, on a machine that settled R = 14 at 3.1 ms a step on 2 ranks (3.3 ms probing): R = 14
    # seed 1 in 42 min on 2 ranks (14.8 s simulated).
    $gf dem plane "${dt[@]}" --R 14 2 6 --seeds 1 2 --workers 1 --ranks 2 --flow-angle 30 --precision 0.5 \
        --length 100 --width 20 --out data/dem/issue11/converged-100x20
    $gf dem sweep data/dem/issue11/converged-20x10 data/dem/issue11/converged-100x20 --out data/dem/issue11/footprint

    # (4) Base: RSA coverage 0.3 and a jammed (saturated) monolayer at R = 6, 14, converged; coverage 0.5 is
    # (1b)'s R6 and R14 rows. About 34 min.
    $gf dem plane "${dt[@]}" --R 6 14 --seeds 1 2 --workers 2 --flow-angle 30 --precision 0.5 --base-coverage 0.3 \
        --out data/dem/issue11/base-0.3
    $gf dem plane "${dt[@]}" --R 6 14 --seeds 1 2 --workers 2 --flow-angle 30 --precision 0.5 --base jammed \
        --out data/dem/issue11/base-jammed
    $gf dem sweep data/dem/issue11/base-0.3 data/dem/issue11/converged-20x10 data/dem/issue11/base-jammed \
        --out data/dem/issue11/base

    # (5) The stopping criterion: ke_stop a decade below and above its 1e-4 m g d, R = 6, 14, converged;
    # 1e-4 is (1b). About 1 h (2026-12-21: 1.8 h, on a machine at half the usual per-core pace).
    for ke in 1e-5 1e-3; do
        $gf dem plane "${dt[@]}" --R 6 14 --seeds 1 2 --workers 2 --flow-angle 30 --precision 0.5 --ke-stop "$ke" \
            --out "data/dem/issue11/ke-stop-$ke"
    done
    $gf dem sweep data/dem/issue11/ke-stop-1e-5 data/dem/issue11/converged-20x10 data/dem/issue11/ke-stop-1e-3 \
        --against ke_stop --out data/dem/issue11/ke-stop

    # (6) Cost: converged bisection vs the descent reaching the same precision, R = 4, side by side; seeds
    # 1 and 2 (0.34 both; seed 2's descent within 0.5 deg needed 0.0625 deg/s, below the default ladder).
    .venv/bin/python benchmarks/bench_plane_protocols.py --R 4 --precision 0.5
    .venv/bin/python benchmarks/bench_plane_protocols.py --R 4 --precision 0.5 --seed 2 --rates 2 1 0.5 0.25 0.125 0.0625
    exit 0
fi

# Main campaign: theta_stop(R), 6 thicknesses x 2 seeds, footprint 20 d x 10 d.
$gf dem plane --protocol bisection --stop-energy translational --R 2 4 6 10 14 20 --seeds 1 2 --out data/dem/plane-20x10 --workers 2 --flow-angle 30 --precision 0.5

# Protocol checks at R = 6, seed 1 (compare with R6-s1 of the campaign): each changes one knob.
$gf dem plane --protocol bisection --stop-energy translational --R 6 --seeds 1 --out data/dem/checks/dwell-0.5 --workers 2 --flow-angle 30 --precision 0.5 --dwell 0.5
$gf dem plane --protocol bisection --stop-energy translational --R 6 --seeds 1 --out data/dem/checks/dwell-2 --workers 2 --flow-angle 30 --precision 0.5 --dwell 2
$gf dem plane --protocol bisection --stop-energy translational --R 6 --seeds 1 --out data/dem/checks/precision-0.25 --workers 2 --flow-angle 30 --precision 0.25
# Footprint: 40 d x 20 d, four times the area.
$gf dem plane --protocol bisection --stop-energy translational --R 6 --seeds 1 --out data/dem/checks/footprint-40x20 --workers 2 --flow-angle 30 --precision 0.5 --length 40 --width 20

# Cross-engine check (issue 12): the main campaign's protocol on LAMMPS at R = 2, 6, 14, then the table.
$gf dem plane --engine lammps --protocol bisection --stop-energy translational --R 2 6 14 --seeds 1 2 --out data/dem/plane-20x10-lammps --workers 1 --flow-angle 30 --precision 0.5
$gf dem compare data/dem/plane-20x10 data/dem/plane-20x10-lammps --out data/dem/cross-engine-plane
# Time step: the same bisections at dt = 2e-5 s (14 % of the Rayleigh time; the default 1e-5 is 7 %).
$gf dem plane --protocol bisection --stop-energy translational --R 14 6 2 --seeds 1 2 --dt 2e-5 \
    --out data/dem/plane-20x10-dt2e-5 --workers 1 --flow-angle 30 --precision 0.5
$gf dem compare data/dem/plane-20x10 data/dem/plane-20x10-dt2e-5 --any-setup --out data/dem/dt-convergence-plane

# A second material (issue 14): the same protocol with sliding friction 0.3, from its study file; about
# 45 min to 2 h on 2 cores (`granflow study --check` prints the estimate). Writes the campaign under
# data/dem/study-friction-0.3/plane/ and the fit's products beside the study file.
$gf study data/dem/study-friction-0.3/study.toml
