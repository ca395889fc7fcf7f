#!/usr/bin/env bash
# The main job: simulate the seed's section-5.3 experiment, write trace.csv,
# summary.json and the figures under out/seed-5.3.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/hm440 sim seed-5.3 --out out/seed-5.3 --plant-only
