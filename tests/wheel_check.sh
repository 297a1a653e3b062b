#!/usr/bin/env bash
# Run the installed wheel from a folder outside the checkout (called by `make wheel-check`).
# $1: the venv the wheel was installed into.
set -euo pipefail
venv="$1"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
"$venv/bin/python" - <<'PY'
import lfdpso_pin, pathlib, sys
src = pathlib.Path(lfdpso_pin.__file__).resolve()
assert "site-packages" in str(src), f"imported from the checkout, not the wheel: {src}"
PY
"$venv/bin/lfdpso-pin" lfd --robot paper-arm --query 0.12 -0.04 0.04 --out lfd.npz
"$venv/bin/lfdpso-pin" plan --robot paper-arm --query 0.12 -0.04 0.04 --obstacle 0.15 -0.01 -0.05 0.04 \
    --particles 20 --iterations 20 --no-progress --out plan.npz
"$venv/bin/lfdpso-pin" demo paper --particles 10 --iterations 5 --no-progress --no-html --out demo >/dev/null
test -s plan.npz && test -s lfd.npz && test -s demo/table.md
echo "wheel check: lfd, plan and demo ran from $(pwd) with $("$venv/bin/python" -c 'import lfdpso_pin; print(lfdpso_pin.__file__)')"
