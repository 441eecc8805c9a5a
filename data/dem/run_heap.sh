#!/usr/bin/env bash
# The heap DEM results shipped in data/dem/, each folder made by one command below, run from the
# repository root after `bash scripts/setup.sh`. Rerunning a command resumes it (finished runs are kept).
# Width 5 d (the paper: 20 d) unless stated; refill over the first 10 d; Q = 2000 grains/s over 5 d is
# 400 grains/(s d), comparable to the paper's 21000 grains/s over 20 d (1050 grains/(s d)) in order.
set -euo pipefail
cd "$(dirname "$0")/../.."
gf=.venv/bin/granflow

# --- Round 1: filled boxes (geometry box), one seed; analysed before theta_heap became the interface angle.
# Box-length study at Q = 2000 grains/s; L = 45 d comes from heap-rates below.
$gf dem heap --lengths 30 60 --rates 2000 --out data/dem/heap-lengths --workers 1
# Flow rates at L = 45 d.
$gf dem heap --lengths 45 --rates 1000 2000 4000 6000 --out data/dem/heap-rates --workers 1

# --- Round 2: the reduced heap (geometry wedge) against the filled box, then at the paper's scale.
# Equivalence at L = 45 and 60 d, Q = 2000 grains/s, two seeds each, same analysis.
$gf dem heap --geometry box --lengths 45 60 --rates 2000 --seeds 1 2 --out data/dem/heap-fullbox --workers 1
$gf dem heap --geometry wedge --lengths 45 60 --rates 2000 --seeds 1 2 --out data/dem/heap-wedge-equivalence --workers 1
# The equivalence table (filled box A against reduced heap B at equal L, W, Q):
#   $gf dem compare data/dem/heap-fullbox data/dem/heap-wedge-equivalence --across-geometry --out data/dem/heap-equivalence
# and the campaigns' later reduced heap (heap-wedge-sealed below: sealed base, frozen bed, 25 deg start, dt 2e-5 s,
# 8 s of flow; L = 60 d only) against the same filled box (they differ in dt and flow time too, hence --any-setup):
#   $gf dem compare data/dem/heap-fullbox data/dem/heap-wedge-sealed --across-geometry --any-setup --out data/dem/heap-equivalence-sealed
# Cross-engine heap point (issue 12): the filled box at L = 45 d on LAMMPS against the LIGGGHTS runs above.
$gf dem heap --engine lammps --geometry box --lengths 45 --rates 2000 --seeds 1 --out data/dem/heap-fullbox-lammps --workers 1
#   $gf dem compare data/dem/heap-fullbox data/dem/heap-fullbox-lammps --out data/dem/cross-engine-heap
# Hysteresis pilot at L = 60 d (the issue asks >= 120 d; this is the first look): the same set-up as the
# equivalence runs (which start at 28 deg, from the erosion side) but started at 19 deg, below theta_stop.
$gf dem heap --geometry wedge --initial-angle 19 --lengths 60 --rates 2000 --seeds 1 2 \
    --out data/dem/heap-hysteresis-pilot-below --workers 1
#   $gf dem hysteresis data/dem/heap-wedge-equivalence data/dem/heap-hysteresis-pilot-below --out data/dem/heap-hysteresis-pilot
# Time step: the reduced heap at L = 45 and 60 d again at dt = 2e-5 s (14 % of the Rayleigh time, against
# 7 % at the default 1e-5), two seeds each; the plane's counterpart is in run_plane.sh.
$gf dem heap --geometry wedge --lengths 45 60 --rates 2000 --seeds 1 2 --dt 2e-5 --out data/dem/heap-wedge-dt2e-5 --workers 1
#   $gf dem compare data/dem/heap-wedge-equivalence data/dem/heap-wedge-dt2e-5 --any-setup --out data/dem/dt-convergence-heap
# Hysteresis at L = 120 d: the same Q approached from the erosion side (28 deg) and from deposition (19 deg),
# at dt = 2e-5 s (checked above).
$gf dem heap --geometry wedge --initial-angle 28 --lengths 120 --rates 2000 4000 --seeds 1 2 --flow-time 8 \
    --bed-depth 18 --dt 2e-5 --out data/dem/heap-hysteresis-above --workers 1
$gf dem heap --geometry wedge --initial-angle 19 --lengths 120 --rates 2000 4000 --seeds 1 2 --flow-time 8 \
    --bed-depth 18 --dt 2e-5 --out data/dem/heap-hysteresis-below --workers 1
#   $gf dem hysteresis data/dem/heap-hysteresis-above data/dem/heap-hysteresis-below --out data/dem/heap-hysteresis
# Box length to saturation (theta_heap changing by < 0.3 deg between the last two lengths) at Q = 2000
# grains/s: bed 18 d deep at its thinnest, the bed deeper than 18 d frozen (--freeze-depth, which takes
# the bed's L^2 part out of the free grains; at 240 d it holds under a fifth of them; the guard checks
# the flow stays 2 d clear of it), started at 25 deg; L = 240 d
# runs on 2 ranks (the <= 90 min check). Until its own L = 120 d runs landed (2026-12-22), Fig. S2 took the
# hysteresis test's (heap-hysteresis-above, started at 28 deg, no freezing) for that length.
# (These ran before --freeze-line, with the line flat per bin: rerun with --freeze-line bins.)
$gf dem heap --geometry wedge --initial-angle 25 --lengths 240 --rates 2000 --seeds 1 2 --flow-time 8 \
    --bed-depth 18 --freeze-depth 18 --freeze-line bins --dt 2e-5 --ranks 2 --out data/dem/heap-wedge-lengths --workers 1
$gf dem heap --geometry wedge --initial-angle 25 --lengths 60 120 --rates 2000 --seeds 1 2 --flow-time 8 \
    --bed-depth 18 --freeze-depth 18 --freeze-line bins --dt 2e-5 --out data/dem/heap-wedge-lengths --workers 2
# (L = 60 d ran as one engine run a heap. L = 120 d runs checkpointed, --checkpoint-interval 1: the flow as
# 8 engine runs of 1 s, each from the restart of the one before, so that a run stopped at a session's end
# goes on after its last finished second on the machine that holds it; the interval is run control, so
# the folder takes them. Done 2026-12-22, both seeds at once, 55 min each on one core:)
$gf dem heap --geometry wedge --initial-angle 25 --lengths 60 120 --rates 2000 --seeds 1 2 --flow-time 8 \
    --bed-depth 18 --freeze-depth 18 --freeze-line bins --dt 2e-5 --checkpoint-interval 1 \
    --out data/dem/heap-wedge-lengths --workers 2
# The check of checkpointing: L = 60 d seed 1 checkpointed, beside the one-run seeds above (the same
# set-up; only the refill's random stream differs, restarted each second):
$gf dem heap --geometry wedge --initial-angle 25 --lengths 60 --rates 2000 --seeds 1 --flow-time 8 \
    --bed-depth 18 --freeze-depth 18 --freeze-line bins --dt 2e-5 --checkpoint-interval 1 \
    --out data/dem/heap-checkpointed --workers 1
#   $gf dem compare data/dem/heap-wedge-lengths data/dem/heap-checkpointed --out data/dem/heap-checkpointed-check
# (set-ups are checked at the points both folders have, here L = 60 d; until 2026-12-24 the rows at other
# lengths took part and --any-setup was needed)
# L = 240 d was not saturated (theta_heap 1.1 deg under L = 120 d). L = 480 d started at 22 deg (2026-12-16,
# stopped after 2.8 s of flow, no result): from a surface below theta_stop of the flowing layer the flow
# front advances by deposition at about 60 d/s (x = 114 d at 2.05 s, 160 d at 2.8 s), so it would reach
# the exit only at about 8 s: never steady within the flow, and each 0.25 s cost 200-270 s on 2 ranks
# (70 000-74 000 grains, 12 700-24 800 frozen), about 2.5 h a run. From 25 deg, as L = 240 d, the front
# runs fast but some 44 000 grains more must be eroded. Next: L = 360 d, the same set-up as 240 d (so the
# same folder), 99 min a run on 2 ranks (seed 1, 2026-12-16: steady from 5.3 s, but its guard failed, the
# flow 1.3 d from the frozen bed: the freeze line was flat per 9 d bin, 1.8 d too high at each bin's
# downhill end; the rows of this folder record freeze_line "bins", which resuming it needs):
$gf dem heap --geometry wedge --initial-angle 25 --lengths 360 --rates 2000 --seeds 1 --flow-time 8 \
    --bed-depth 18 --freeze-depth 18 --freeze-line bins --dt 2e-5 --ranks 2 --out data/dem/heap-wedge-lengths --workers 1
# L = 360 d again with the freeze line straight between the bins' centres (the default since), seeds 1
# and 2, one per session; the same set-up otherwise, so Fig. S2 and the saturation test take it beside
# the folder above (seed 1, 2026-12-16: 90 min, usable, steady only from 6.55 s of the 8 s of flow;
# seed 2, 2026-12-22: 135 min on a slower machine, steady from 3.8 s). The surface breathes with a
# period near 3 s at this length: a next run wants 12-16 s of flow (--flow-time; a checkpointed run
# made since 2026-12-22 is lengthened by rerunning its command with the longer time, on its machine):
$gf dem heap --geometry wedge --initial-angle 25 --lengths 360 --rates 2000 --seeds 1 2 --flow-time 8 \
    --bed-depth 18 --freeze-depth 18 --dt 2e-5 --ranks 2 --out data/dem/heap-wedge-lengths-linear --workers 1
# (seed 2 with --checkpoint-interval 1 added, so that it spans sessions on the machine that holds it; the
# interval is run control, the folder takes it)
# Seed 2 lengthened to 12 s of flow on the machine that held its run folder (2026-12-22, 72 min on 2
# ranks: its segment 8, from before the last segment wrote a restart, again, then 9-12); seed 1's 8 s
# result stands beside it:
$gf dem heap --geometry wedge --initial-angle 25 --lengths 360 --rates 2000 --seeds 2 --flow-time 12 \
    --bed-depth 18 --freeze-depth 18 --dt 2e-5 --ranks 2 --checkpoint-interval 1 \
    --out data/dem/heap-wedge-lengths-linear --workers 1
# Seed 1 at 12 s too (its one-run 8 s result could not be lengthened: this ran it from the start,
# checkpointed, across two sessions on the same machine, 2026-12-22: 179 min on 2 ranks; it replaces the
# 8 s result):
$gf dem heap --geometry wedge --initial-angle 25 --lengths 360 --rates 2000 --seeds 1 --flow-time 12 \
    --bed-depth 18 --freeze-depth 18 --dt 2e-5 --ranks 2 --checkpoint-interval 1 \
    --out data/dem/heap-wedge-lengths-linear --workers 1
# The sealed glued base (--base sealed: the wedge's glued grains, overlapping, hold the bed by
# themselves, so the wedge has no mesh wall, which is most of the fixes' cost): L = 60 d, seeds 1 and 2, the set-up of
# heap-wedge-lengths's L = 60 d runs otherwise (so `dem compare ... --any-setup` sets them side by side):
$gf dem heap --geometry wedge --base sealed --initial-angle 25 --lengths 60 --rates 2000 --seeds 1 2 --flow-time 8 \
    --bed-depth 18 --freeze-depth 18 --freeze-line bins --dt 2e-5 --out data/dem/heap-wedge-sealed --workers 2
#   $gf dem compare data/dem/heap-wedge-lengths data/dem/heap-wedge-sealed --any-setup --out data/dem/heap-base-sealed
# (its 120, 240 and 360 d rows are "missing": only L = 60 d ran over the sealed base)
# Width: W = 15 d against W = 5 d at the saturated length, 240 d, at one rate per width, 500 grains/(s d):
# the theta_heap(R) campaign's set-up (heap-saturated-rates, below) at Q = 2500 grains/s 5 d wide and at
# Q = 7500 15 d wide, so the pair differs in width alone. Both with 5 s of flow, not 8: the 15 d heap costs
# 3.52 times the 5 d one per simulated second (bench_heap.py --variants sealed wide --lengths 90,
# 2026-12-24, one core, idle: 760.6 against 216.1 s, 24 933 against 8339 grains), so 8 s would take
# about 3 h on 2 ranks (3.5 x the 5 d run's 52 min), more than a session; with 5 s about 2 h. Run each
# 15 d seed alone from a session's start.
#   $gf dem heap --geometry wedge --base sealed --initial-angle 25 --lengths 240 --rates 2500 \
#       --seeds 1 2 --flow-time 5 --bed-depth 24 --freeze-depth 24 --dt 2e-5 --ranks 2 --checkpoint-interval 1 \
#       --out data/dem/heap-width-5 --workers 1
# (seed 1, 2026-12-25: 53 min on 2 ranks, bed settling 348 s, usable, R = 8.57 d vertical, guard 8.3 d;
# seed 2 next, 55 min, usable, R = 9.00 d vertical, guard 7.7 d.
# A 15 d seed was first started on that machine and stopped after 8 min: its bed settled 3.4 times
# slower than the 5 d one, 16.7 against 57 steps/s. Seed 1 ran alone in a later session on that machine:
# 156 min on 2 ranks, usable; seed 2 alone across two sessions there, never steady in its 5 s (the heap
# breathed, period near 2 s), then lengthened to 8 s by the second command below: 265 min in all, usable.)
#   $gf dem heap --geometry wedge --base sealed --initial-angle 25 --lengths 240 --width 15 --rates 7500 \
#       --seeds 1 2 --flow-time 5 --bed-depth 24 --freeze-depth 24 --dt 2e-5 --ranks 2 --checkpoint-interval 1 \
#       --out data/dem/heap-width-15 --workers 1
#   $gf dem heap --geometry wedge --base sealed --initial-angle 25 --lengths 240 --width 15 --rates 7500 \
#       --seeds 2 --flow-time 8 --bed-depth 24 --freeze-depth 24 --dt 2e-5 --ranks 2 --checkpoint-interval 1 \
#       --out data/dem/heap-width-15 --workers 1
#   $gf dem compare data/dem/heap-width-5 data/dem/heap-width-15 --across-width --out data/dem/heap-width
# and what the shorter flow does to the 5 d heap (5 s against the campaign's 8 s at Q = 2500; its other
# rates "missing"):
#   $gf dem compare data/dem/heap-saturated-rates data/dem/heap-width-5 --any-setup --out data/dem/heap-width-window
# theta_heap(R) at the saturated length: the box-length study (both L = 360 d seeds at 12 s, 2026-12-22)
# gives 240 -> 360 d -0.21 +- 0.26 deg, under the 0.3 deg criterion, so L = 240 d; >= 4 rates
# spanning R = 3-12 d, 2 seeds; Fig. 3 and the report take it once two rates are usable there. The rates
# come from R ~ Q^0.64, measured at L = 120 d (R = 6.6 d at 2000 grains/s, 10.3 d at 4000): 600, 1200,
# 2500 and 5000 grains/s for R of about 3, 4.6, 7.6 and 12 d.
#   $gf dem heap --geometry wedge --base sealed --initial-angle 25 --lengths 240 --rates 600 1200 2500 5000 \
#       --seeds 1 2 --flow-time 8 --bed-depth 24 --freeze-depth 24 --dt 2e-5 --ranks 2 --checkpoint-interval 1 \
#       --out data/dem/heap-saturated-rates --workers 1
# Seed 1 at Q = 600 ran first (2026-12-24, 40 min on 2 ranks, rates listed 600 5000 2500 1200 --seeds 1):
# intermittent (surface-speed CV 1.32, stalled 55 % of the time), so not usable; R = 3.72 d vertical, guard 16 d.
# A continuous flow at W = 5 d needs a higher rate than 600: try 900-1000 for the lowest point.
# Seed 1 at Q = 1000 next (2026-12-24, 45 min on 2 ranks, rates listed 1000 5000 3000 1800 --seeds 1 2):
# intermittent too (surface-speed CV 0.79, stalled 20 %), so not usable; R = 3.39 d vertical, guard 13.6 d.
# At this length the surface speed's CV falls with the rate, 1.32 at 600, 0.79 at 1000 and 0.17-0.19 at 2000
# grains/s (heap-wedge-lengths, L = 240 d; 0.06-0.10 at L <= 120 d): the heap turns intermittent
# between 1000 and 2000 grains/s (the CV crosses the 0.5 limit near 1400 by interpolation in log Q, 280
# grains/(s d)), so R under about 5-6 d has no continuous flow at this length. The rates
# since: 1800, 2500, 3500 and 5000 grains/s, evenly spaced in log Q from just above that limit to where
# the guard still leaves some 5 d, for R of about 6.7, 8.4, 10.4 and 12.4 d by R ~ Q^0.64 (from
# L = 240 d's 7.1-7.2 d vertical at 2000 grains/s). Seed 1 at 5000 ran first (--rates 5000 1800 --seeds 1,
# 2026-12-24, 58 min on 2 ranks: usable, R = 13.79 d vertical, guard 4.1 d; 1800 was stopped at the
# session's end). Then seed 1 at the other rates (--rates 1800 2500 3500 --seeds 1, 2026-12-24: 1800 resumed
# from its 5 finished segments on the same machine, 68 min in all, usable, R = 7.38 d vertical; 2500 in
# 52 min, usable, R = 8.32 d), then seed 2 at all four by the whole command, its rates in run order
# (seed 2 at 5000 first, 2026-12-24: 103 min on 2 ranks on a slower machine, usable, R = 13.82 d vertical,
# guard 3.6 d; 2500 was stopped as it began, for the session's end. Seed 2 at 2500 and 3500 were then
# started side by side on one rank each, --ranks 1 --workers 2, and stopped after 21 min: each made the
# bed's settling in 807 s against 361-473 s on 2 ranks. Seed 2 at 2500 on 2 ranks, 2026-12-24: 97 min,
# usable, R = 8.45 d vertical, guard 7.8 d; 3500 was stopped as it began, for the session's end. Seed 2
# at 3500 on 2 ranks, 2026-12-24: 97 min, usable, R = 11.00 d vertical, guard 5.4 d; 1800 was stopped
# after 2 of its 8 segments, for the session's end, and resumed from them on the same machine, 2026-12-25:
# 96 min in all over two sessions, usable, R = 6.78 d vertical, guard 9.3 d. All four rates have 2 seeds):
$gf dem heap --geometry wedge --base sealed --initial-angle 25 --lengths 240 --rates 5000 2500 3500 1800 \
    --seeds 1 2 --flow-time 8 --bed-depth 24 --freeze-depth 24 --dt 2e-5 --ranks 2 --checkpoint-interval 1 \
    --out data/dem/heap-saturated-rates --workers 1
# (a deeper bed and freeze depth than at Q = 2000: the flow reaches deeper at higher Q; check the guard.
# The sealed base, a new folder's: the same heap as rsa at L = 60 d (heap-base-sealed.md), 0.79 of the
# cost at 180 d. Estimated on 2 ranks: about 40 min a run at L = 240 d, 65 min at 360 d.)

