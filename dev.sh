#!/usr/bin/env bash
# graspkit developer entry point. Needs only Python >= 3.10 on the machine.
#
#   bash dev.sh demo        # set up .venv, then the bundled model on the bundled sample scene
#   bash dev.sh test        # set up .venv, then run the whole test suite (what CI runs)
#   bash dev.sh test-fast   # the suite without end-to-end runs marked slow
#   bash dev.sh lint        # ruff check + ruff format --check
#   bash dev.sh setup       # only create/refresh .venv
#
# Extra arguments go to the command (pytest options, Hydra overrides).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

PY=${PYTHON:-python3}
VENV=${GRASPKIT_VENV:-.venv}
PLUGINS=(plugins/contact_graspnet_repr plugins/l2g_repr plugins/monograsp_repr)

# Mitsuba's llvm_ad_rgb (render.variant=auto picks it where it runs, ~2.5x faster than scalar_rgb)
# needs the LLVM runtime: install it where we can (root + apt-get), else say what falls back.
ensure_llvm() {
  # Dr.Jit's LLVM backend aborts with the LLVM 14/15 some images ship: want 17 or newer
  if ldconfig -p 2>/dev/null | grep -qE 'libLLVM(\.so\.|-)(1[7-9]|[2-9][0-9])'; then return 0; fi
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "== installing the LLVM runtime for Mitsuba's llvm_ad_rgb (apt-get install libllvm19)" >&2
    if (apt-get install -y -qq libllvm19 >/dev/null 2>&1 || { apt-get update -qq >/dev/null 2>&1 &&
        apt-get install -y -qq libllvm19 >/dev/null 2>&1; }); then return 0; fi
  fi
  echo "== warning: no LLVM runtime (apt-get install libllvm19 as root); rendering falls back to" \
       "scalar_rgb, about 2.5x slower" >&2
}

setup() {
  ensure_llvm
  if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
  fi
  local stamp="$VENV/.graspkit-setup" want
  want=$(cat pyproject.toml constraints.txt "${PLUGINS[@]/%//pyproject.toml}" | sha256sum | cut -d' ' -f1)
  if [ "$(cat "$stamp" 2>/dev/null || true)" != "$want" ]; then
    # torch's CUDA build is ~3 GB of wheels and 5.5 GB installed: pip's cache would keep a second
    # copy of every wheel (a CI machine once ran out of disk here), so it is off for set-up
    export PIP_NO_CACHE_DIR=1
    echo "== setting up $VENV (torch is large: a few minutes the first time; $(df -h --output=avail . 2>/dev/null | tail -n 1 | tr -d ' ') free here)" >&2
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    # torch/torchvision first, pinned (constraints.txt explains why)
    "$VENV/bin/python" -m pip install --quiet -c constraints.txt torch torchvision
    local editable=()
    for p in "${PLUGINS[@]}"; do editable+=(-e "$p"); done
    "$VENV/bin/python" -m pip install --quiet -c constraints.txt -e ".[data,dev]" "${editable[@]}"
    echo "$want" > "$stamp"
  fi
}

cmd=${1:-help}
shift || true
case "$cmd" in
  setup) setup ;;
  demo) setup; exec "$VENV/bin/graspkit" infer checkpoint=bundled scene=bundled "$@" ;;
  test) setup; exec "$VENV/bin/python" -m pytest -q "$@" ;;
  test-fast) setup; exec "$VENV/bin/python" -m pytest -q -m "not slow" "$@" ;;
  lint) setup; "$VENV/bin/ruff" check . && "$VENV/bin/ruff" format --check . ;;
  *) sed -n '2,12p' "$0"; [ "$cmd" = help ] ;;
esac
