#!/usr/bin/env bash
# COCO pipelines on a generated dataset (issue 13): pycocotools loads `docksim dataset`'s
# COCO file, decodes every RLE segmentation to the dataset's mask_visib PNG, and COCOeval
# on the ground truth (keypoints with the category's kpt_oks_sigmas, segm, bbox) gives
# AP 1.0. Python packages go into a virtual environment, target/pyenv. Exits 77 with one
# line when python3, its venv module or the packages (PyPI) are not available. About a
# minute on 2 cores once built, plus the first install.
set -euo pipefail
cd "$(dirname "$0")/../.."
skip() {
    echo "coco test skipped: $1"
    exit 77
}
command -v python3 >/dev/null || skip "no python3 on PATH"
venv=target/pyenv
if [ ! -x "$venv/bin/python" ]; then
    if ! python3 -m venv "$venv" >/dev/null 2>&1; then
        rm -rf "$venv"
        # Debian's python3 has venv in a package of its own: install it when root.
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
            apt-get install -y --no-install-recommends python3-venv >/dev/null 2>&1 || true
        fi
        python3 -m venv "$venv" >/dev/null 2>&1 \
            || { rm -rf "$venv"; skip "python3 -m venv failed (Debian: apt-get install python3-venv)"; }
    fi
fi
if ! "$venv/bin/python" -c "import pycocotools, numpy, PIL" 2>/dev/null; then
    timeout 300 "$venv/bin/pip" install -q --timeout 20 --retries 1 pycocotools numpy pillow \
        >/dev/null 2>&1 \
        || skip "pip install pycocotools numpy pillow failed (PyPI unreachable?)"
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cargo run -q -p sim --bin docksim -- dataset scenes/compound.json --frames 8 --seed 3 \
    --occluded-fraction 0.5 --randomize-lighting --randomize-noise --out "$out/ds"
"$venv/bin/python" tests/coco/coco_eval.py "$out/ds"
