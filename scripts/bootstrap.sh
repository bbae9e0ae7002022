#!/usr/bin/env bash
# Set-up for `make demo` / `make test`: Debian packages (when root), .venv, the package.
# Idempotent: a second run with nothing changed only checks and returns.
#   scripts/bootstrap.sh          # what the demo needs
#   scripts/bootstrap.sh --test   # plus what the tests need (can-utils, QEMU for vcan, ...)
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
want_test=0
[[ "${1:-}" == "--test" ]] && want_test=1

debs=()
"$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
    echo "vehicle-stack: needs Python >= 3.11 ($PY is $("$PY" -V 2>&1))" >&2; exit 1; }
"$PY" -c 'import ensurepip, venv' 2>/dev/null || debs+=(python3-venv)
if ((want_test)); then
    command -v log2asc >/dev/null || debs+=(can-utils)
    # deploy/'s unit files are checked with systemd-analyze verify (no systemd needs to run)
    command -v systemd-analyze >/dev/null || debs+=(systemd)
    # the kernel-vcan test: QEMU + busybox initramfs when this kernel has no vcan
    if [[ ! -e /sys/class/net/vcan0 ]]; then
        command -v qemu-system-x86_64 >/dev/null || debs+=(qemu-system-x86)
        command -v busybox >/dev/null || debs+=(busybox-static)
        command -v cpio >/dev/null || debs+=(cpio)
    fi
fi

if ((${#debs[@]})); then
    if [[ $(id -u) == 0 ]]; then
        echo "vehicle-stack: installing Debian packages: ${debs[*]}" >&2
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq --no-install-recommends "${debs[@]}" >/dev/null
    elif [[ " ${debs[*]} " == *" python3-venv "* ]]; then
        echo "vehicle-stack: run as root or: sudo apt-get install ${debs[*]}" >&2; exit 1
    else
        echo "vehicle-stack: not root: tests needing ${debs[*]} will be skipped" \
             "(sudo apt-get install ${debs[*]})" >&2
    fi
fi

[[ -x .venv/bin/python ]] || "$PY" -m venv .venv
stamp=".venv/.stamp-$(cat pyproject.toml | sha256sum | cut -c1-16)"
if [[ ! -f "$stamp" ]]; then
    .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip
    .venv/bin/python -m pip install -q --disable-pip-version-check -e ".[test]"
    rm -f .venv/.stamp-*
    touch "$stamp"
fi
