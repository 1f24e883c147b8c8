#!/usr/bin/env bash
# Installs everything on a fresh Debian machine of this kind (run as root): system packages, then a
# virtual environment in .venv with the project and its test/training extras.
set -euo pipefail
cd "$(dirname "$0")/.."
if command -v apt-get >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  APT_PKGS="festival flite espeak-ng libespeak-ng1 sox libsndfile1 festvox-kallpc16k festvox-kdlpc16k
            festvox-us-slt-hts festvox-italp16k festvox-itapc16k asterisk-core-sounds-en-wav asterisk-core-sounds-en
            fortunes fortunes-min fortunes-de fortunes-es fortunes-it fortunes-br fortunes-ru fortunes-pl
            blender xvfb xauth libxtst6 python3-numpy"   # last line: the real `blender -b` and UI tests (libxtst6: the Esc key event)
  missing=$(for p in $APT_PKGS; do dpkg -s "$p" >/dev/null 2>&1 || echo "$p"; done)
  if [ -n "$missing" ]; then
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends $missing >/dev/null
  fi
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/pip install -q --disable-pip-version-check -e ".[test,train,blender]"
