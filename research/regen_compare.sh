#!/bin/sh
# Re-run the afmscan compare cases quoted in docs/results.md at the new default (issue 13). One process.
set -x
afmscan compare samples/cs20ng_grating_5um_256.gwy --out /tmp/i13_cmp_cs20 --scheduler synchronous --quiet --no-cache --force > research/out_compare_cs20.txt 2>&1
for c in mpc linear; do
  afmscan compare samples/cs20ng_grating_5um_256.gwy --patterns raster,spiral,square-spiral,lissajous,rosette,cycloid,zigzag,rotated-lines \
      --fractions 0.1 --line-rates 1Hz,10Hz,100Hz --controller $c --out /tmp/i13_cmp_speeds_$c --scheduler synchronous --quiet --no-cache --force \
      > research/out_compare_speeds_$c.txt 2>&1
done
afmscan compare /work/shared/data/afm/PMN-PT_height_m.npy --size 4um --out /tmp/i13_cmp_pmn --scheduler synchronous --quiet --no-cache --force > research/out_compare_pmn.txt 2>&1
echo done > research/regen_compare_done.txt
