#!/usr/bin/env bash
# Reproduces the committed tables: evaluates all committed models (tract, release build) on the
# test split, writes models/results.md, results-heading.md, results-beyond.md (and the same
# methods on the validation runs, results-beyond-val.md) and SVG plots to
# models/plots/, then runs the full reproduction test. Needs the shared data ($QUADPOSNET_SHARED/data, default ../shared/data).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
# main table: the paper's three methods and the heading-frame MH, every seed committed (0..4)
target/release/quadposnet eval --dataset d2,d3,cf --arch quadnet,sh,mh,mh-heading --seeds 5 \
  --out models/plots
mv models/plots/results.md models/results.md
# heading-frame SH/MH next to QuadNet
target/release/quadposnet eval --dataset d2,d3,cf --arch quadnet,sh-heading,mh-heading --seeds 5 \
  --out models/plots/heading
mv models/plots/heading/results.md models/results-heading.md
# issue 17: seed ensembles (+ens), the mean over the session's IMUs (+imus), models trained on
# all IMUs (-allimu) and the learned σ (-nll models, with its calibration); the cosine
# learning-rate decay (-cos), the misalignment/bias augmentation (-aug) and the misalignment
# alone (-augrot), the context of 4 successive windows (-ctx) and the four DOTs stacked as
# input channels (-stack, D3 only: D2 has single-DOT runs), each trained for the best
# method of one dataset only (d2:/d3: rows), and the NED MH on all IMUs (D2), each paired with
# the same method's plain recipe on IMU_1
target/release/quadposnet eval --dataset d2,d3 \
  --arch quadnet,mh,mh+ens,mh+imus,mh-heading,mh-heading+ens,mh-heading+imus,mh-heading-allimu,mh-heading-allimu+ens,mh-heading-allimu+imus,mh-heading-allimu+imus+ens,mh-heading-nll,mh-heading-nll+ens,d2:mh-cos,d2:mh-cos+ens,d2:mh-aug,d2:mh-aug+ens,d2:mh-aug+imus,d3:mh-heading-cos,d3:mh-heading-cos+ens,d3:mh-heading-aug,d3:mh-heading-aug+ens,d3:mh-heading-aug+imus,d2:mh-allimu,d2:mh-allimu+ens,d2:mh-allimu+imus,d2:mh-allimu+imus+ens,d2:mh-augrot,d2:mh-augrot+ens,d2:mh-augrot+imus,d3:mh-heading-augrot,d3:mh-heading-augrot+ens,d3:mh-heading-augrot+imus,d2:mh-ctx,d2:mh-ctx+ens,d3:mh-heading-ctx,d3:mh-heading-ctx+ens,d3:mh-heading-stack,d3:mh-heading-stack+ens \
  --seeds 5 --out target/eval-beyond
mv target/eval-beyond/results.md models/results-beyond.md
# the same methods on the validation runs (the numbers issue 17's methods are chosen by; the
# -nll models' σ was recalibrated on these runs, so their calibration here is not a test)
target/release/quadposnet eval --dataset d2,d3 \
  --arch quadnet,mh,mh+ens,mh+imus,mh-heading,mh-heading+ens,mh-heading+imus,mh-heading-allimu,mh-heading-allimu+ens,mh-heading-allimu+imus,mh-heading-allimu+imus+ens,mh-heading-nll,mh-heading-nll+ens,d2:mh-cos,d2:mh-cos+ens,d2:mh-aug,d2:mh-aug+ens,d2:mh-aug+imus,d3:mh-heading-cos,d3:mh-heading-cos+ens,d3:mh-heading-aug,d3:mh-heading-aug+ens,d3:mh-heading-aug+imus,d2:mh-allimu,d2:mh-allimu+ens,d2:mh-allimu+imus,d2:mh-allimu+imus+ens,d2:mh-augrot,d2:mh-augrot+ens,d2:mh-augrot+imus,d3:mh-heading-augrot,d3:mh-heading-augrot+ens,d3:mh-heading-augrot+imus,d2:mh-ctx,d2:mh-ctx+ens,d3:mh-heading-ctx,d3:mh-heading-ctx+ens,d3:mh-heading-stack,d3:mh-heading-stack+ens \
  --seeds 5 --only val --out target/eval-beyond-val
mv target/eval-beyond-val/results.md models/results-beyond-val.md
# PNG copies of the SVG plots, when librsvg's converter is installed (apt-get install librsvg2-bin).
if command -v rsvg-convert >/dev/null; then
  for f in models/plots/*.svg; do rsvg-convert -w 900 "$f" -o "${f%.svg}.png"; done
else
  echo "rsvg-convert not found (apt-get install librsvg2-bin): SVG plots only"
fi
cargo test --release --test models models_shared:: -- --include-ignored
