# Sourced by scripts/fresh-check.sh and docker/smoke.sh. podman_conf FILE writes a
# containers.conf there and exports CONTAINERS_CONF: runc and explicit ulimits, because crun
# refuses hybrid cgroup hierarchies and podman's default rlimits (nofile 1048576) exceed what a
# process without CAP_SYS_RESOURCE may set (VMs, CI runners). Harmless elsewhere.
podman_conf() {
  local nofile nproc_l
  nofile=$(ulimit -Hn)
  if [ "$nofile" = unlimited ] || [ "$nofile" -gt 1048576 ]; then nofile=1048576; fi
  nproc_l=$(ulimit -Hu)
  if [ "$nproc_l" = unlimited ] || [ "$nproc_l" -gt 32768 ]; then nproc_l=32768; fi
  cat > "$1" <<CONF
[containers]
default_ulimits = ["nofile=$nofile:$nofile", "nproc=$nproc_l:$nproc_l"]
[engine]
runtime = "runc"
CONF
  export CONTAINERS_CONF=$1
}
