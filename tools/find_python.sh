#!/usr/bin/env bash
# Print the path of a Python interpreter of version $1 (e.g. 3.13): PATH first, then pyenv's versions.
# Fails with a message that says what to install, so `make` never builds a venv on the wrong Python.
set -euo pipefail
want="${1:?usage: find_python.sh X.Y}"
candidates=("python$want")
root="${PYENV_ROOT:-$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")}"
for p in "$root"/versions/"$want".*/bin/python"$want"; do candidates+=("$p"); done
for c in "${candidates[@]}"; do
  if path=$(command -v "$c" 2>/dev/null) && [ -x "$path" ] &&
     [ "$("$path" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = "$want" ]; then
    "$path" -c 'import sys; print(sys.executable)'; exit 0
  fi
done
cat >&2 <<MSG
error: Python $want was not found on PATH nor under $root/versions/.
  The bpy wheel for this Blender release needs exactly Python $want. Install it, e.g.
    pyenv install $want        (or: apt-get install python$want python$want-venv)
  then run make again.
MSG
exit 1
