#!/bin/bash
# BENCHMARKS.md "Sharded renders". Run from the repository root after
# `cargo build --release -p ivray-cli`; B= and S= pick another binary or scene.
# Shard overhead: one whole render against 4 shards rendered one after another, and the merge.
set -e
B=${B:-target/release/ivray}
S=${S:-examples/lecture.iv}
F="--size 1024x1024 --spp 4 --sampler jittered --threads 2 -q"
D=$(mktemp -d)
t() { local s=$(date +%s.%N); "$@"; echo "$(echo "$(date +%s.%N) - $s" | bc)"; }
for run in 1 2 3; do
  whole=$(t $B render $S $F -o $D/full.pfm)
  shards=0
  for i in 0 1 2 3; do x=$(t $B render $S $F --tile $i/4 -o $D/s$i.exr); shards=$(echo "$shards + $x" | bc); done
  merge=$(t $B merge $D/s0.exr $D/s1.exr $D/s2.exr $D/s3.exr -o $D/m.pfm)
  cmp $D/m.pfm $D/full.pfm
  echo "run $run: whole ${whole}s, 4 shards ${shards}s, merge ${merge}s"
done
rm -rf $D
