#!/usr/bin/env bash
# Creates a venv with Embree (PyPI embreex) and runs the ray-casting comparison.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
[ -x .venv-embree/bin/python ] || { python3 -m venv .venv-embree && .venv-embree/bin/pip install -q embreex numpy; }
.venv-embree/bin/python scripts/bench_rays_vs_embree.py "$@"
