#!/usr/bin/env python3
"""Checks that the programs link neither Ipopt, Bullet nor protobuf (docs/architecture.md §1):
those live in liboptrack_ipopt.so, liboptrack_bullet.so and liboptrack_egm_codec.so, loaded on
first use, so that a command that
needs neither does not load them at start-up. Also checks that each module is beside the
programs and links its library.
  check_needed.py BIN_DIR PROGRAM..."""
import pathlib, re, subprocess, sys

heavy = re.compile(r'lib(ipopt|coinmumps|dmumps|mumps|Bullet\w*|LinearMath\w*|protobuf\w*)[-.]')
modules = {'liboptrack_ipopt.so': 'libipopt', 'liboptrack_bullet.so': 'libBulletDynamics',
           'liboptrack_egm_codec.so': 'libprotobuf-lite'}


def needed(path):
    out = subprocess.run(['readelf', '-d', str(path)], check=True, capture_output=True, text=True).stdout
    return re.findall(r'\(NEEDED\)\s+Shared library: \[([^\]]+)\]', out)


bin_dir = pathlib.Path(sys.argv[1])
bad = []
for program in sys.argv[2:]:
    libs = needed(bin_dir / program)
    bad += [f'{program} links {lib}' for lib in libs if heavy.match(lib)]
for module, lib in modules.items():
    path = bin_dir / module
    if not path.exists():
        bad.append(f'{module} is not in {bin_dir}')
    elif not any(n.startswith(lib) for n in needed(path)):
        bad.append(f'{module} does not link {lib}')
for b in bad:
    print(b)
print(f'{len(sys.argv) - 2} programs and {len(modules)} modules checked, {len(bad)} problems')
sys.exit(1 if bad else 0)
