#!/usr/bin/env bash
# Set up Tandem on a fresh Debian/Ubuntu machine (system libraries, virtual environment,
# Python packages) if needed, then run the demo or the tests.
#   bash deploy/run.sh demo [tandem up flags]   # the simulated demo: tandem up with defaults
#   bash deploy/run.sh test [pytest flags]      # the whole test suite
#   bash deploy/run.sh lint                     # ruff check, ruff format --check, mypy (what CI runs first)
#   bash deploy/run.sh lock                     # refresh deploy/constraints.txt (then run the tests)
#   bash deploy/run.sh <tandem subcommand> ...  # e.g. bash deploy/run.sh bench planner
# The Python packages are installed at the exact versions of deploy/constraints.txt.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
what="${1:-demo}"; shift || true

say() { printf '[setup] %s\n' "$*" >&2; }

# 1. System libraries: open3d needs libusb-1.0 (and libgomp) on Debian/Ubuntu.
need_apt=()
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so' || need_apt+=(libusb-1.0-0)
ldconfig -p 2>/dev/null | grep -q 'libgomp.so' || need_apt+=(libgomp1)
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; elif command -v sudo >/dev/null; then SUDO="sudo"; else
    say "missing system libraries: ${need_apt[*]}; install them with: apt-get install ${need_apt[*]}"; exit 1; fi
  say "installing system libraries: ${need_apt[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

# 2. Virtual environment with the project and its Python packages.
PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for c in python3.11 python3.12 python3.10 python3; do
    if command -v "$c" >/dev/null && "$c" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then PY="$c"; break; fi
  done
fi
[ -n "$PY" ] || { say "need Python >= 3.10"; exit 1; }
constraints="deploy/constraints.txt"

# Refresh the lock: the newest versions pyproject.toml allows, resolved in a fresh venv.
if [ "$what" = lock ]; then
  tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
  say "resolving the newest allowed versions in a fresh venv (a few minutes)"
  "$PY" -m venv "$tmp/venv"
  "$tmp/venv/bin/python" -m pip install -q -e ".[test,dev]"
  {
    head -n 2 "$constraints"
    "$tmp/venv/bin/python" -m pip freeze --exclude-editable | grep -vi '^tandem[=@ ]'
  } > "$tmp/constraints.txt"
  mv "$tmp/constraints.txt" "$constraints"
  say "wrote $constraints; now run: bash deploy/run.sh test (it reinstalls from the new lock)"
  exit 0
fi

if [ ! -x .venv/bin/python ]; then
  say "creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
stamp=".venv/.tandem-installed"
want="$(cat pyproject.toml "$constraints" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  say "installing Python packages (first time: a few minutes)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -c "$constraints" -e ".[test,dev]"
  echo "$want" > "$stamp"
fi

case "$what" in
  demo) exec .venv/bin/tandem up "$@" ;;
  test) exec .venv/bin/python -m pytest "$@" ;;
  lint)
    .venv/bin/ruff check .
    .venv/bin/ruff format --check .
    exec .venv/bin/mypy ;;
  *) exec .venv/bin/tandem "$what" "$@" ;;
esac
