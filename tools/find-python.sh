#!/usr/bin/env sh
# Print a Python >= 3.12 interpreter that actually runs (pyenv shims may exist but fail).
for c in "${PYTHON:-}" python3.14 python3.13 python3.12 python3 python; do
  [ -n "$c" ] || continue
  if "$c" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; then
    command -v "$c" 2>/dev/null || echo "$c"; exit 0
  fi
done
# pyenv installs that are not the active version
for c in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[2-9]*/bin/python3; do
  if [ -x "$c" ] && "$c" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; then
    echo "$c"; exit 0
  fi
done
echo "fem-lb: no Python >= 3.12 found (set PYTHON=/path/to/python3.12)" >&2
exit 1
