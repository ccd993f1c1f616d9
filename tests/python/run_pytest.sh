#!/usr/bin/env bash
# run_pytest.sh PYTHON TEST_DIR: the module's pytest suite, or exit 77
# (CTest: skipped) with a message where pytest is not installed.
set -euo pipefail
python=$1 dir=$2
if ! "$python" -c "import pytest" 2>/dev/null; then
  echo "python_module: skipped: $python has no pytest (Debian: apt-get install python3-pytest)"
  exit 77
fi
exec "$python" -m pytest -q -p no:cacheprovider "$dir"
