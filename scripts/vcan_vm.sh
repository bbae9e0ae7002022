#!/usr/bin/env bash
# Run a command on a real kernel vcan0 when this machine's kernel has no CAN:
# Debian's own kernel (the version linux-image-amd64 depends on, downloaded and unpacked,
# never installed) boots under QEMU TCG with a busybox initramfs that loads the virtio,
# 9p and CAN modules, mounts this machine's root read-only over virtio-9p, OUTDIR
# writable at the same path, creates vcan0 and runs CMD chrooted into the root, in the
# repository. CMD's output goes to OUTDIR/console.log, its exit code to OUTDIR/rc, and
# the script exits with it.
#   scripts/vcan_vm.sh OUTDIR 'CMD'
# Needs qemu-system-x86, busybox-static, cpio (scripts/bootstrap.sh --test installs them).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
cache=${VCAN_VM_CACHE:-$repo/.vcan-vm}
[[ $# -eq 2 ]] || { echo "usage: $0 OUTDIR CMD" >&2; exit 2; }
mkdir -p "$1" "$cache"
out=$(cd "$1" && pwd)
cmd=$2

pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
if [[ -z "$pkg" && $(id -u) == 0 ]]; then
    apt-get update -qq && pkg=$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
fi
[[ -n "$pkg" ]] || { echo "vcan_vm: no Debian kernel package found (apt-get update?)" >&2; exit 1; }
ver=${pkg#linux-image-}
kdir=$cache/$ver
if [[ ! -f $kdir/boot/vmlinuz-$ver ]]; then
    echo "vcan_vm: fetching $pkg" >&2
    tmp=$(mktemp -d)
    (cd "$tmp" && { apt-get download "$pkg" >/dev/null 2>&1 || { apt-get update -qq && apt-get download "$pkg" >/dev/null 2>&1; }; })
    dpkg -x "$tmp"/"$pkg"_*.deb "$kdir.part" && rm -rf "$tmp" && mv "$kdir.part" "$kdir"
fi

# the initramfs is rebuilt whenever this script changes (its init is written below)
initrd=$cache/initrd-$ver-$(sha256sum "$0" | cut -c1-12).cpio.gz
if [[ ! -f $initrd ]]; then
    root=$(mktemp -d)
    mkdir -p "$root"/{bin,mods,proc,sys,dev,mnt,loaded}
    cp "$(command -v busybox)" "$root/bin/busybox"
    mods="virtio_ring virtio virtio_pci_modern_dev virtio_pci_legacy_dev virtio_pci netfs fscache 9pnet 9pnet_virtio 9p can can-raw can-dev vcan"
    for m in $mods; do
        f=$(find "$kdir/lib/modules/$ver" -name "$m.ko" -o -name "${m//-/_}.ko" | head -n 1)
        [[ -n "$f" ]] && cp "$f" "$root/mods/$m.ko"
    done
    cat > "$root/init" <<'INIT'
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev
# no depmod: load in passes until every module is in
for pass in 1 2 3 4 5 6; do
    for f in /mods/*.ko; do
        m=$(basename "$f" .ko); [ -e "/loaded/$m" ] && continue
        insmod "$f" 2>/dev/null && touch "/loaded/$m"
    done
done
out=$(sed -n 's/.*vcanvm_out=\([^ ]*\).*/\1/p' /proc/cmdline)
# cache=loose: the root is read-only here, so the guest may cache what it looked up (the
# Python imports do thousands of lookups; uncached, each is a round trip to QEMU)
mount -t 9p -o trans=virtio,version=9p2000.L,ro,multidevs=remap,msize=262144,cache=loose hostroot /mnt
mount -t proc proc /mnt/proc; mount -t sysfs sys /mnt/sys; mount -t devtmpfs dev /mnt/dev
# /tmp stays the host's (read-only: the repository or OUTDIR may be under it); a tmpfs at
# /dev/shm is the scratch space (TMPDIR) and what Zenoh's shared memory needs
mount -t tmpfs run /mnt/run 2>/dev/null
mkdir -p /mnt/dev/shm && mount -t tmpfs shm /mnt/dev/shm
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 out "/mnt$out"
chroot /mnt /bin/sh -c "ip link set lo up; ip link add dev vcan0 type vcan && ip link set up vcan0" \
    > "/mnt$out/vm.log" 2>&1
ls /loaded >> "/mnt$out/vm.log"
chroot /mnt /bin/sh -c "cd \"\$(cat $out/cwd)\" && . $out/env && exec /bin/sh $out/cmd.sh" \
    > "/mnt$out/console.log" 2>&1
echo $? > "/mnt$out/rc"
sync
poweroff -f
INIT
    chmod +x "$root/init"
    (cd "$root" && find . | cpio -o -H newc --quiet | gzip -1) > "$initrd.part" && mv "$initrd.part" "$initrd"
    rm -rf "$root"
fi

printf '%s\n' "$cmd" > "$out/cmd.sh"
printf '%s\n' "$repo" > "$out/cwd"
{ printf 'export PATH=%q HOME=%q LANG=C.UTF-8 TMPDIR=/dev/shm\n' "$PATH" "${HOME:-/root}"; } > "$out/env"
rm -f "$out/rc"
# -cpu Nehalem (x86-64-v2, numpy's baseline), not max: with max, QEMU 7.2's TCG offers AVX2,
# numpy dispatches its AVX2 kernels, and under that emulation they went wrong (a numpy
# argsort check and a replay segfaulted; the live stack had every QP "primal infeasible")
timeout "${VCAN_VM_TIMEOUT:-900}" qemu-system-x86_64 -accel tcg -cpu "${VCAN_VM_CPU:-Nehalem}" \
    -m 2048 -smp 2 \
    -nographic -no-reboot -monitor none -serial "file:$out/serial.log" \
    -kernel "$kdir/boot/vmlinuz-$ver" -initrd "$initrd" \
    -append "console=ttyS0 rdinit=/init panic=-1 quiet vcanvm_out=$out" \
    -virtfs "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap" \
    -virtfs "local,path=$out,mount_tag=out,security_model=none,multidevs=remap" >/dev/null
[[ -f $out/rc ]] || { echo "vcan_vm: the VM did not finish (see $out/serial.log)" >&2; exit 1; }
exit "$(cat "$out/rc")"
