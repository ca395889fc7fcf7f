#!/usr/bin/env bash
# Create .venv (if needed) and install hm440 with its test extras from pyproject.toml,
# then compile the numba kernels this version of the sources lacks (hm440 warmup), so
# that no run compiles in its middle. Quick when nothing changed: pip runs only when
# pyproject.toml differs from the one last installed (the install is editable, so a
# source change needs none), and the warm-up only when the kernels' cache lacks them.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
STAMP=.venv/.hm440-installed      # sha256 of the pyproject.toml installed
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ "$(cat "$STAMP" 2>/dev/null)" != "$want" ] || ! .venv/bin/python -c "import hm440.cli" 2>/dev/null; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  # --no-compile: Python writes each module's bytecode when it is first imported instead
  # of pip compiling every installed file (a fresh install: 50 s -> 23 s here)
  .venv/bin/python -m pip install --quiet --no-compile -e ".[test]"
  echo "$want" > "$STAMP"
fi
# "$@": hm440 warmup's options (scripts/test.sh adds the tools group)
.venv/bin/python -m hm440.cli warmup "$@"
