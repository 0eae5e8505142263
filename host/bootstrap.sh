# Shared set-up for tests/run and host/run: sourced, not executed.
# Creates .venv with the package and its extras, and checks (or, as root, installs) Debian packages.

STIFFGRIP_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
STIFFGRIP_VENV="${STIFFGRIP_VENV:-$STIFFGRIP_ROOT/.venv}"

# Debian packages the firmware build, its upload without PlatformIO (avrdude: `stiffgrip flash
# --hex`), simavr runs, the C++ codec tests and the headless-browser tests of the live view
# (chromium) need.
STIFFGRIP_DEBIAN_PACKAGES="gcc-avr avr-libc binutils-avr arduino-core-avr avrdude simavr libsimavr-dev g++ make python3-venv chromium"

stiffgrip_missing_debian_packages() {
    local missing="" package
    for package in $STIFFGRIP_DEBIAN_PACKAGES; do
        dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" \
            || missing="$missing $package"
    done
    echo "${missing# }"
}

stiffgrip_ensure_debian_packages() {
    command -v dpkg-query >/dev/null 2>&1 || {
        echo "stiffgrip: this set-up expects Debian or Ubuntu (dpkg-query not found)." >&2
        echo "Install by hand: $STIFFGRIP_DEBIAN_PACKAGES" >&2
        return 1
    }
    local missing
    missing="$(stiffgrip_missing_debian_packages)"
    [ -z "$missing" ] && return 0
    if [ "$(id -u)" -eq 0 ]; then
        echo "stiffgrip: installing Debian packages: $missing"
        apt-get update -q
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q $missing
    else
        echo "stiffgrip: these Debian packages are missing: $missing" >&2
        echo "Install them with:  sudo apt-get install -y $missing" >&2
        echo "then run this command again." >&2
        return 1
    fi
}

stiffgrip_ensure_venv() {
    local extras="$1"
    local stamp="$STIFFGRIP_VENV/.stiffgrip-installed-$extras"
    if [ ! -x "$STIFFGRIP_VENV/bin/python" ]; then
        python3 -m venv "$STIFFGRIP_VENV" || {
            echo "stiffgrip: could not create a venv; install python3-venv (Debian) and retry." >&2
            return 1
        }
    fi
    # Reinstall only when pyproject.toml changed since the last install.
    if [ ! -f "$stamp" ] || [ "$STIFFGRIP_ROOT/pyproject.toml" -nt "$stamp" ]; then
        "$STIFFGRIP_VENV/bin/python" -m pip install -q --upgrade pip
        "$STIFFGRIP_VENV/bin/python" -m pip install -q -e "$STIFFGRIP_ROOT[$extras]"
        touch "$stamp"
    fi
}
