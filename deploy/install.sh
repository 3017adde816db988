#!/bin/sh
# Install the Kobot-T controller on a robot running Raspberry Pi OS Bookworm (Lite, 32-bit on a
# Pi Zero W). Run it as root from the unpacked Pi bundle (`make pi-bundle` on a PC):
#
#   sudo sh install.sh --robot-id 3
#
# What it does, each step also in docs/robot.md ('Installing on the robot'):
#   1. apt: python3-venv python3-numpy python3-smbus2 python3-serial python3-crcmod python3-opencv
#      python3-picamera2 i2c-tools (Raspberry Pi OS's own builds: PyPI has no numpy or OpenCV
#      wheels for the Zero's ARMv6), and turns the I2C bus on (raspi-config);
#   2. a `kobot` system user in the groups i2c, video and dialout;
#   3. a venv at /opt/kobot/venv made with --system-site-packages, so it uses those packages,
#      and the kobot wheel installed into it with --no-deps;
#   4. /etc/kobot/robot.toml from the template (only if there is none yet; root:kobot, mode 640);
#   5. the systemd template unit kobot@.service (not enabled: that is the last step, by hand).
#
# Options: --robot-id N (put into a new robot.toml), --no-apt (skip step 1), --no-system (skip
# steps 2 and 5 and the ownership of step 4: for trying it out as a normal user with --prefix),
# --prefix DIR (default /opt/kobot), --etc DIR (default /etc/kobot),
# --systemd-dir DIR (default /etc/systemd/system), --python PY (default /usr/bin/python3).
set -eu

HERE=$(cd "$(dirname "$0")" && pwd)
PREFIX=/opt/kobot
ETC=/etc/kobot
SYSTEMD_DIR=/etc/systemd/system
PYTHON=/usr/bin/python3   # the system's Python: its packages are the ones apt installs
ROBOT_ID=""
# the RnB board sends the robot ID in one byte, 255 meaning none: protocol/robot.toml's
# max_robot_id (tests/test_robot_constants.py keeps this the same)
MAX_ROBOT_ID=254
DO_APT=yes
DO_SYSTEM=yes
APT_PACKAGES="python3-venv python3-numpy python3-smbus2 python3-serial python3-crcmod python3-opencv python3-picamera2 i2c-tools"

usage() { sed -n '2,23p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
while [ $# -gt 0 ]; do
    case "$1" in
        --robot-id) ROBOT_ID=${2:-}; shift 2 ;;
        --no-apt) DO_APT=no; shift ;;
        --no-system) DO_SYSTEM=no; shift ;;
        --prefix) PREFIX=${2:-}; shift 2 ;;
        --etc) ETC=${2:-}; shift 2 ;;
        --systemd-dir) SYSTEMD_DIR=${2:-}; shift 2 ;;
        --python) PYTHON=${2:-}; shift 2 ;;
        -h|--help) usage ;;
        *) echo "install.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
case "$ROBOT_ID" in
    "" ) ;;
    *[!0-9]*) echo "install.sh: --robot-id must be a number 0..$MAX_ROBOT_ID, got '$ROBOT_ID'" >&2; exit 2 ;;
esac
if [ -n "$ROBOT_ID" ] && [ "$ROBOT_ID" -gt "$MAX_ROBOT_ID" ]; then
    echo "install.sh: --robot-id must be 0..$MAX_ROBOT_ID (the RnB board sends one byte, 255 means none), got $ROBOT_ID" >&2; exit 2
fi

set -- "$HERE"/kobot-*.whl
[ -f "$1" ] || { echo "install.sh: no kobot-*.whl beside this script: run it from the unpacked bundle" >&2; exit 2; }
WHEEL=$1
if [ "$DO_SYSTEM" = yes ] || [ "$DO_APT" = yes ]; then
    [ "$(id -u)" = 0 ] || { echo "install.sh: run it as root (sudo sh install.sh ...), or with --no-apt --no-system" >&2; exit 2; }
fi

step() { echo "==> $*"; }

if [ "$DO_APT" = yes ]; then
    step "1. Raspberry Pi OS packages: $APT_PACKAGES"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $APT_PACKAGES
    if command -v raspi-config >/dev/null 2>&1; then
        raspi-config nonint do_i2c 0   # 0 = enable
    fi
fi

if [ "$DO_SYSTEM" = yes ]; then
    step "2. the kobot system user"
    if ! id kobot >/dev/null 2>&1; then
        useradd --system --home-dir /var/lib/kobot --no-create-home --shell /usr/sbin/nologin kobot
    fi
    for group in i2c video dialout; do
        if getent group "$group" >/dev/null; then usermod -a -G "$group" kobot; fi
    done
fi

step "3. venv with the system's packages at $PREFIX/venv, kobot installed --no-deps"
mkdir -p "$PREFIX"
"$PYTHON" -m venv --system-site-packages "$PREFIX/venv"
"$PREFIX/venv/bin/python" -m pip install --no-deps --force-reinstall --no-index -q "$WHEEL"
cp "$HERE/README-robot.txt" "$PREFIX/README-robot.txt" 2>/dev/null || true

step "4. the config in $ETC"
mkdir -p "$ETC"
if [ -e "$ETC/robot.toml" ]; then
    echo "    $ETC/robot.toml exists: left as it is"
else
    sed "s/^robot_id = ROBOT_ID/robot_id = ${ROBOT_ID:-ROBOT_ID}/" "$HERE/robot.toml.example" >"$ETC/robot.toml"
    chmod 640 "$ETC/robot.toml"
    if [ "$DO_SYSTEM" = yes ]; then chown root:kobot "$ETC/robot.toml"; fi
    if [ -n "$ROBOT_ID" ]; then todo="paste the swarm key into it"; else todo="set robot_id and paste the swarm key"; fi
    echo "    wrote $ETC/robot.toml: $todo"
fi

if [ "$DO_SYSTEM" = yes ]; then
    step "5. the service kobot@.service"
    install -m 644 "$HERE/kobot@.service" "$SYSTEMD_DIR/kobot@.service"
    if [ -d /run/systemd/system ]; then systemctl daemon-reload; fi
fi

"$PREFIX/venv/bin/kobot" protocol check >/dev/null 2>&1 || {
    echo "install.sh: the installed kobot does not run ($PREFIX/venv/bin/kobot protocol check); check that step 1 installed python3-numpy" >&2
    exit 1
}
echo
echo "Installed kobot $("$PREFIX/venv/bin/python" -c 'from importlib.metadata import version; print(version("kobot"))') in $PREFIX/venv."
echo "Next (docs/robot.md): reboot if I2C was just enabled; edit $ETC/robot.toml;"
echo "  sudo $PREFIX/venv/bin/kobot run --algo beeclust --config $ETC/robot.toml --duration 10"
echo "  sudo systemctl enable --now kobot@srla     # or kobot@beeclust, kobot@lba, kobot@rla"
