#!/bin/sh
# Re-run the commands behind docs/figures and the docs' tables (issue 13). One process at a time.
set -x
afmscan tune --weighting inverse-optimal --scheduler synchronous --quiet --no-cache --out docs/figures \
    --plot docs/figures/tune-inverse-optimal.png --force > research/out_tune_inverse.txt 2>&1
afmscan tune --weighting output --scheduler synchronous --quiet --no-cache --out docs/figures \
    --plot docs/figures/tune-output.png --force > research/out_tune_output.txt 2>&1
afmscan fgm-study --word-sizes 16,18,20,22,24,26,28,32 --iterations 100 \
    --plot docs/figures/fgm-study-inverse-optimal.png --force --json > docs/figures/fgm-study-inverse-optimal.json
afmscan fgm-study --word-sizes 16,18,20,22,24,26,28,32 --iterations 100 > research/out_fgm_study_inverse.txt 2>&1
afmscan fgm-study --horizon 12 --word-sizes 16,18,20,22,24,26,28,32 --iterations 100 > research/out_fgm_study_inverse_N12.txt 2>&1
afmscan fgm-study --weighting output --weights 0.06,1,10 --word-sizes 16,18,20,22,24,26,28,32 --iterations 100 \
    --plot docs/figures/fgm-study-output.png --force --json > docs/figures/fgm-study-output.json
afmscan fgm-study --weighting output --weights 0.06,1,10 --word-sizes 16,18,20,22,24,26,28,32 --iterations 100 > research/out_fgm_study_output.txt 2>&1
afmscan fgm-study --j-check 40 --word-sizes 16,18,19,20,21,22,24,26,28,32 --iterations 100 > research/out_fgm_study_inverse_J40.txt 2>&1
afmscan step --amplitude 8um --plot docs/figures/step_8um.png --force > research/out_step_8um.txt 2>&1
afmscan step --amplitude 1um --plot docs/figures/step_1um.png --force > research/out_step_1um.txt 2>&1
afmscan step --tuning paper-contrast --amplitude 8um --plot docs/figures/step_8um_paper_contrast.png --force > research/out_step_8um_pc.txt 2>&1
afmscan step --sweep 0.25um,0.5um,1um,2um,5um,8um,8.57um,10um,14um,20um,25um,28um,30um --duration 60ms > research/out_sweep_default.txt 2>&1
afmscan step --tuning paper-contrast --sweep 0.25um,0.5um,1um,1.5um,2um,3um,5um,7um,7.2um,7.465um,8um,10um,14um,20um,25um,30um --duration 60ms > research/out_sweep_pc.txt 2>&1
afmscan bench faults > research/out_faults_default.txt 2>&1
afmscan bench faults --tuning paper-contrast --no-margins > research/out_faults_pc.txt 2>&1
afmscan bench faults --weighting output > research/out_faults_output.txt 2>&1
echo done > research/regen_done.txt
