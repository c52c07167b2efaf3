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

setup() {
  if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
  fi
  local stamp="$VENV/.graspkit-setup" want
  want=$(cat pyproject.toml constraints.txt "${PLUGINS[@]/%//pyproject.toml}" | sha256sum | cut -d' ' -f1)
  if [ "$(cat "$stamp" 2>/dev/null || true)" != "$want" ]; then
    echo "== setting up $VENV (torch is large: a few minutes the first time)" >&2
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
