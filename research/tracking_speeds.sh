#!/bin/sh
# Tracking error (setpoint minus measured position, RMS / max in nm) per pattern, speed and
# controller, the table of docs/results.md, by afmscan image without the equal-time raster
# (afmscan compare refuses that raster above 97.7 Hz lines at 256 px, i.e. for paths at >= 10 Hz).
for p in spiral square-spiral lissajous rosette cycloid zigzag rotated-lines; do
  line="| $p |"
  for f in 1Hz 10Hz 100Hz; do for c in mpc linear; do
    r=$(afmscan image samples/cs20ng_grating_5um_256.gwy --pattern $p --fraction 0.1 --line-rate $f --controller $c \
        --no-raster --no-rrd --out /tmp/i13_track --force --no-progress --json 2>/dev/null \
        | python3 -c "import json,sys; t=json.load(sys.stdin)['tracking']; print('%.3g / %.3g' % (t['rms_m']*1e9, t['max_m']*1e9))")
    line="$line $r |"
  done; done
  echo "$line"
done
