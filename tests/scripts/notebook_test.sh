#!/usr/bin/env bash
# Executes docs/notebooks/explore.ipynb headless with the given scl binary (test `notebook`):
#   tests/scripts/notebook_test.sh path/to/scl
# The executed copy goes to a temporary directory (the committed notebook stays without outputs);
# any cell error makes nbconvert, and so this test, fail. SCL_NOTEBOOK_FIGURES=DIR (passed
# through) also saves the figures there as PNG.
set -euo pipefail
scl="${1:?usage: notebook_test.sh path/to/scl}"
root="$(cd "$(dirname "$0")/../.." && pwd)"
command -v jupyter-nbconvert >/dev/null || {
  echo "notebook_test: jupyter-nbconvert missing (scripts/install-deps installs it)" >&2; exit 1; }
tmp="$(mktemp -d "${TMPDIR:-/tmp}/notebook_test.XXXXXX")"
trap 'rm -rf "$tmp"' EXIT
# Jupyter, IPython and matplotlib state in the temporary directory: no writes to $HOME, no races.
export JUPYTER_RUNTIME_DIR="$tmp/runtime" IPYTHONDIR="$tmp/ipython" MPLCONFIGDIR="$tmp/mpl"
export SCL_ROOT="$root" SCL_BINARY="$scl" PYDEVD_DISABLE_FILE_VALIDATION=1
start=$(date +%s)
jupyter-nbconvert --to notebook --execute --ExecutePreprocessor.kernel_name=python3 \
  --ExecutePreprocessor.timeout=120 --output-dir "$tmp" --output explore.executed.ipynb \
  "$root/docs/notebooks/explore.ipynb"
echo "notebook_test: executed in $(( $(date +%s) - start )) s"
