#!/usr/bin/python3
"""Tiles a LAMMPS data file (atom_style sphere, as `dragsim export` writes it) k times along x,
for a larger box with the same packing: tile_data.py IN OUT K. Velocities are dropped (the
file then starts at rest). Used by bench.sh for a wide box in the memory measurement."""
import sys

src, dst, k = sys.argv[1], sys.argv[2], int(sys.argv[3])
lines = open(src).read().splitlines()
atoms_at = next(i for i, l in enumerate(lines) if l.startswith("Atoms"))
end = next((i for i, l in enumerate(lines) if l.startswith("Velocities")), len(lines))
atoms = [l.split() for l in lines[atoms_at + 1:end] if l.strip()]
def box_line(axis):
    return next(l for l in lines if l.split()[-2:] == [axis + "lo", axis + "hi"])
xlo, xhi = (float(v) for v in box_line("x").split()[:2])
types = next(l for l in lines if l.split()[-2:] == ["atom", "types"])
width = xhi - xlo
out = [lines[0] + f" (tiled {k} times along x)", "", f"{len(atoms) * k} atoms", types.strip(), "",
       f"{xlo} {xlo + k * width} xlo xhi", box_line("y").strip(), box_line("z").strip()]
out += ["", "Atoms # sphere", ""]
n = 0
for t in range(k):
    for a in atoms:
        n += 1
        x = float(a[4]) + t * width
        # Image flags (after x y z) would count crossings of the old width: written as 0.
        out.append(" ".join([str(n), a[1], a[2], a[3], repr(x)] + a[5:7] + ["0"] * len(a[7:])))
open(dst, "w").write("\n".join(out) + "\n")
