#!/usr/bin/env bash
# Project set-up and entry points. Usage:
#   scripts/dev.sh run  [ARGS...]   create/update .venv, install the project with the [app]
#                                   extra, run the main job: the dashboard (python -m app ARGS)
#                                   on the shipped surrogates
#   scripts/dev.sh model [ARGS...]  install the solver and UQ (with the [figures] extra for the
#                                   study figures), then python -m model ARGS (default: demo)
#   scripts/dev.sh test [PYTEST ARGS...]  create/update .venv with test extras, install
#                                   Debian's chromium when missing, lint, run the test suite
#                                   on 2 workers (PYTEST_WORKERS=N to change, 0 for none)
set -euo pipefail
cd "$(dirname "$0")/.."

find_python() {
    # Python >= 3.12 is required (Panel >= 1.10). Prefer python3.12 on PATH, then pyenv.
    for cand in python3.12 python3.13; do
        if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; assert sys.version_info >= (3, 12)' 2>/dev/null; then
            command -v "$cand"; return
        fi
    done
    for cand in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do
        if [ -x "$cand" ]; then echo "$cand"; return; fi
    done
    echo "error: Python >= 3.12 not found (needed by Panel >= 1.10)" >&2; exit 1
}

ensure_venv() {
    local extras="$1"
    if [ ! -x .venv/bin/python ]; then
        "$(find_python)" -m venv .venv
        .venv/bin/python -m pip install -q --upgrade pip
    fi
    # Numba compiles once and caches (model kernels use cache=True).
    .venv/bin/python -m pip install -q -e ".${extras}"
}

cmd="${1:-run}"; shift || true
case "$cmd" in
    run)
        ensure_venv "[app]"
        exec .venv/bin/python -m app "$@"
        ;;
    model)
        ensure_venv "[figures]"
        exec .venv/bin/python -m model "${@:-demo}"
        ;;
    test)
        ensure_venv "[test]"
        if ! command -v chromium >/dev/null 2>&1 && [ ! -x /usr/bin/chromium ]; then
            if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq chromium >/dev/null;
            else sudo apt-get update -qq && sudo apt-get install -y -qq chromium >/dev/null; fi
        fi
        .venv/bin/ruff check model app tests benchmarks
        # one test module per worker (module fixtures are built once); PYTEST_WORKERS=0
        # (or -n 0 among the arguments) runs in this process, one test at a time
        exec .venv/bin/python -m pytest -n "${PYTEST_WORKERS:-2}" --dist loadfile "$@"
        ;;
    *)
        echo "usage: scripts/dev.sh run|model|test [ARGS...]" >&2; exit 2
        ;;
esac
