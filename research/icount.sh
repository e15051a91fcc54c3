#!/bin/sh
# instructions per closed-loop sample by callgrind: icount.sh N:gamma:J kind  (two runs, difference)
spec=$1; kind=$2; n1=${3:-2000}; n2=${4:-12000}
cnt() {
  valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.$$.out python research/loop_icount.py $spec $kind $1 >/dev/null 2>/tmp/cg.$$.err
  grep -E "^summary|^totals" /tmp/cg.$$.out | head -1 | awk '{print $2}'
}
a=$(cnt $n1); b=$(cnt $n2)
python3 -c "print('$spec $kind: %.0f instructions per sample' % (($b - $a) / ($n2 - $n1)))"
rm -f /tmp/cg.$$.out /tmp/cg.$$.err
