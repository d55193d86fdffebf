#!/usr/bin/env bash
# The Python package's tests (README, "Python"): a fresh virtual environment outside the
# tracked tree ($CARGO_TARGET_DIR/python-venv, default target/python-venv), `pip install
# ./python` into it (maturin builds the extension in release mode), pytest, numpy and nibabel
# from PyPI, the command line the tests compare with (`cargo build --bin glyphmarch`, the debug
# build `cargo test` leaves behind; GLYPHMARCH_BIN set names another and skips the build), then
# pytest with the Khronos validation layer on (GLYPHMARCH_VALIDATION=1: any validation error
# fails the call that caused it).
#
# Needs what `bash .ci/setup` installs (python3-venv among it) and Rust. The interpreter is
# /usr/bin/python3 where there is one (Debian's), else the first python3 on PATH; set
# GLYPHMARCH_PYTHON to choose another. Extra arguments go to pytest (e.g. -k fit).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
start=$SECONDS
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
python=${GLYPHMARCH_PYTHON:-}
if [ -z "$python" ]; then
  if [ -x /usr/bin/python3 ]; then python=/usr/bin/python3; else python=$(command -v python3); fi
fi
venv=$CARGO_TARGET_DIR/python-venv
echo "--- python: $("$python" --version 2>&1) ($python); virtual environment $venv"
rm -rf "$venv"
"$python" -m venv "$venv"
pip=("$venv/bin/python" -m pip --disable-pip-version-check)
"${pip[@]}" install --quiet --progress-bar off pytest numpy nibabel
echo "--- pip install ./python (maturin, release build of the extension)"
"${pip[@]}" install --progress-bar off ./python
if [ -z "${GLYPHMARCH_BIN:-}" ]; then
  echo "--- the command line the tests compare with"
  cargo build --bin glyphmarch --quiet
  export GLYPHMARCH_BIN=$CARGO_TARGET_DIR/debug/glyphmarch
fi
export GLYPHMARCH_VALIDATION=1
echo "--- pytest ($((SECONDS - start)) s of setup and build)"
# From the repository root, so the source folder python/glyphmarch (no extension module in it)
# cannot shadow the installed package; no cache or bytecode written into the tree.
PYTHONDONTWRITEBYTECODE=1 "$venv/bin/python" -m pytest -p no:cacheprovider -q python/tests "$@"
echo "--- python/run-tests.sh took $((SECONDS - start)) s"
