#!/usr/bin/python3
"""Checks a trajectory that `dragsim export DIR --from --to --every --out FILE` wrote, with the
readers other people use (gsd 2.7, MDAnalysis 2.4.2, an XML parser), against states replayed
on their own by `dragsim replay DIR --step K --out STATE.h5` and read with h5py.

Usage: HDF5_PLUGIN_PATH=build/hdf5_plugins /usr/bin/python3 tests/check_trajectory.py
           gsd|h5md|pvd FILE --steps K1,K2,... --lx LX --ly LY --dt DT --state K=STATE.h5 [...]

Prints one line per check passed; on the first failure exits 1 with what differed. Values
are compared bit for bit where the file holds doubles.
"""
import argparse
import os
import sys
import xml.etree.ElementTree as ElementTree


def fail(message):
    sys.exit("check_trajectory.py: " + message)


try:
    import numpy as np
    import h5py
except Exception as e:  # noqa: BLE001 - any import failure is reported the same way
    fail("cannot import numpy/h5py (Debian: python3-numpy, python3-h5py): %s" % e)


def same_bits(a, b, what):
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if a.shape != b.shape:
        fail("%s: shape %s, expected %s" % (what, a.shape, b.shape))
    a, b = a.ravel(), b.ravel()
    differ = np.nonzero(a.view(np.uint64) != b.view(np.uint64))[0]
    if differ.size:
        i = differ[0]
        fail("%s: %d values differ, first at flat index %d: %r, expected %r" % (what, differ.size, i, a[i], b[i]))


def equal(a, b, what):
    if not np.array_equal(np.asarray(a), np.asarray(b)):
        fail("%s: %r, expected %r" % (what, a, b))


def read_state(path):
    """The replayed state's bodies, as the checkpoint stores them."""
    try:
        with h5py.File(path, "r") as f:
            s = {name: f["bodies/" + name][()] for name in
                 ("x", "y", "vx", "vy", "omega", "radius", "mass", "image_x", "image_y")}
            s["step"] = int(f.attrs["step"])
            s["has_tracer"] = bool(f.attrs["has_tracer"])
            return s
    except OSError as e:
        fail("cannot read %s (zstd: is HDF5_PLUGIN_PATH the build's hdf5_plugins?): %s" % (path, e))


def expected_types(s):
    """0 small, 1 large (larger than the smallest grain), 2 tracer (body 0)."""
    first = 1 if s["has_tracer"] else 0
    smallest = s["radius"][first:].min()
    types = np.where(s["radius"] > smallest, 1, 0).astype(np.uint32)
    if s["has_tracer"]:
        types[0] = 2
    return types


def check_gsd(args, states):
    try:
        import gsd.hoomd
    except Exception as e:  # noqa: BLE001
        fail("cannot import gsd (Debian: python3-gsd): %s" % e)
    with gsd.hoomd.open(args.file, "rb") as t:
        equal(len(t), len(args.steps), "GSD frame count")
        equal([int(f.configuration.step) for f in t], args.steps, "GSD steps")
        print("gsd: %d frames at steps %s" % (len(t), args.steps))
        for k, step in enumerate(args.steps):
            if step not in states:
                continue
            s, f = states[step], t[k]
            n = s["x"].size
            equal(f.configuration.dimensions, 2, "configuration/dimensions")
            box = f.configuration.box
            equal(box.dtype, np.float32, "box type")
            equal(box, np.array([args.lx, args.ly, 1, 0, 0, 0], dtype=np.float32), "configuration/box")
            equal(f.particles.N, n, "particles/N")
            equal(f.particles.types, ["small", "large", "tracer"], "particles/types")
            equal(f.particles.typeid, expected_types(s), "particles/typeid")
            p = f.particles.position
            equal(p.dtype, np.float64, "position type (float64, so that the doubles survive)")
            # The writer centres the box: GSD x = x - lx/2 in binary64, which numpy recomputes.
            half_x, half_y = np.float64(args.lx) / 2, np.float64(args.ly) / 2
            same_bits(p[:, 0], s["x"] - half_x, "frame %d position x (x - lx/2)" % k)
            same_bits(p[:, 1], s["y"] - half_y, "frame %d position y (y - ly/2)" % k)
            same_bits(p[:, 2], np.zeros(n), "frame %d position z" % k)
            if not ((p[:, 0] >= -half_x).all() and (p[:, 0] < half_x).all() and (p[:, 1] >= -half_y).all()
                    and (p[:, 1] < half_y).all()):
                fail("frame %d: positions outside HOOMD's box [-L/2, L/2)" % k)
            # Undone: x = GSD x + lx/2, exact where x >= lx/4 (Sterbenz), else within 2 ulp of lx/2.
            back = p[:, 0] + half_x
            exact = s["x"] >= half_x / 2
            same_bits(back[exact], s["x"][exact], "frame %d x back from GSD (x >= lx/4)" % k)
            if (np.abs(back - s["x"]) > 2 * np.spacing(half_x)).any():
                fail("frame %d: x back from GSD differs by more than 2 ulp of lx/2" % k)
            v = f.particles.velocity
            same_bits(v, np.stack([s["vx"], s["vy"], np.zeros(n)], axis=1), "frame %d velocity" % k)
            equal(f.particles.image, np.stack([s["image_x"], s["image_y"], np.zeros(n, np.int32)], axis=1),
                  "frame %d image" % k)
            same_bits(f.particles.diameter, 2 * s["radius"], "diameter")
            same_bits(f.particles.mass, s["mass"], "mass")
            same_bits(f.log["particles/omega"], s["omega"], "frame %d log/particles/omega" % k)
            print("gsd: frame %d (step %d) equals the replayed state: %d bodies, bit for bit" % (k, step, n))


def check_h5md(args, states):
    try:
        import warnings
        warnings.simplefilter("ignore")
        import MDAnalysis
        from MDAnalysis.coordinates.H5MD import H5MDReader
    except Exception as e:  # noqa: BLE001
        fail("cannot import MDAnalysis (Debian: python3-mdanalysis): %s" % e)
    # Reduced units have no unit attribute, so convert_units=False; Universe(FILE,
    # convert_units=False) passes that to H5MDReader.parse_n_atoms in 2.4.2 (a TypeError),
    # hence an empty Universe of the file's atoms and load_new.
    n_atoms = H5MDReader.parse_n_atoms(args.file)
    u = MDAnalysis.Universe.empty(n_atoms, trajectory=False)
    u.load_new(args.file, format="H5MD", convert_units=False)
    equal(u.trajectory.n_frames, len(args.steps), "H5MD n_frames")
    print("h5md: MDAnalysis reads %d frames of %d atoms" % (u.trajectory.n_frames, u.atoms.n_atoms))
    with h5py.File(args.file, "r") as h:
        equal(list(h["h5md"].attrs["version"]), [1, 1], "h5md version")
        for who in ("author", "creator"):
            if "name" not in h["h5md/" + who].attrs:
                fail("h5md/%s has no name" % who)
        traj = h["particles/trajectory"]
        equal(traj["box"].attrs["dimension"], 3, "box dimension")
        equal([b.decode() for b in traj["box"].attrs["boundary"]], ["periodic", "none", "none"], "box boundary")
        equal(traj["position/step"][()], args.steps, "position/step")
        for k, ts in enumerate(u.trajectory):
            step = args.steps[k]
            equal(ts.data["step"], step, "MDAnalysis step of frame %d" % k)
            same_bits(ts.time, step * args.dt, "MDAnalysis time of frame %d" % k)
            equal(ts.dimensions, np.array([args.lx, args.ly, 1, 90, 90, 90], dtype=np.float32),
                  "MDAnalysis box of frame %d" % k)
            if step not in states:
                continue
            s = states[step]
            n = s["x"].size
            equal(u.atoms.n_atoms, n, "n_atoms")
            xyz = np.stack([s["x"], s["y"], np.zeros(n)], axis=1)
            # MDAnalysis keeps float32: the positions must be the rounding of the doubles.
            equal(ts.positions.dtype, np.float32, "MDAnalysis position type")
            equal(ts.positions, xyz.astype(np.float32), "MDAnalysis positions of frame %d" % k)
            equal(ts.velocities, np.stack([s["vx"], s["vy"], np.zeros(n)], axis=1).astype(np.float32),
                  "MDAnalysis velocities of frame %d" % k)
            # The file itself holds the doubles.
            same_bits(traj["position/value"][k], xyz, "H5MD position/value of frame %d" % k)
            same_bits(traj["velocity/value"][k], np.stack([s["vx"], s["vy"], np.zeros(n)], axis=1),
                      "H5MD velocity/value of frame %d" % k)
            equal(traj["image/value"][k], np.stack([s["image_x"], s["image_y"], np.zeros(n, np.int32)], axis=1),
                  "H5MD image/value of frame %d" % k)
            equal(traj["species"][()], expected_types(s), "H5MD species")
            same_bits(traj["diameter"][()], 2 * s["radius"], "H5MD diameter")
            same_bits(traj["mass"][()], s["mass"], "H5MD mass")
            print("h5md: frame %d (step %d) equals the replayed state: %d atoms (float32 in MDAnalysis, "
                  "float64 in the file)" % (k, step, n))


def vtp_arrays(path):
    root = ElementTree.parse(path).getroot()
    piece = root.find("PolyData/Piece")
    if root.get("type") != "PolyData" or piece is None:
        fail("%s is not VTK XML polydata" % path)
    arrays = {}
    for parent in ("PointData", "CellData", "Points", "Verts", "Lines"):
        for a in piece.findall(parent + "/DataArray"):
            values = np.array([float(x) for x in (a.text or "").split()])  # Python's float(): correctly rounded
            arrays[parent + "/" + a.get("Name")] = values.reshape(-1, int(a.get("NumberOfComponents", "1")))
    return piece, arrays


def check_pvd(args, states):
    root = ElementTree.parse(args.file).getroot()
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        fail("%s is not a VTK Collection" % args.file)
    sets = root.findall("Collection/DataSet")
    equal(len(sets), 2 * len(args.steps), "DataSet count (bodies and chains a frame)")
    folder = os.path.dirname(os.path.abspath(args.file))
    files = {}
    for d in sets:
        path = os.path.join(folder, d.get("file"))
        if not os.path.isfile(path):
            fail("%s names %s, which does not exist" % (args.file, d.get("file")))
        files[(round(float(d.get("timestep")) / args.dt), d.get("name"))] = path
    equal(sorted(files), sorted((k, w) for k in args.steps for w in ("bodies", "chains")), "frames by time")
    print("pvd: %d frames, every named file exists" % len(args.steps))
    for step, s in states.items():
        n = s["x"].size
        piece, a = vtp_arrays(files[(step, "bodies")])
        equal(int(piece.get("NumberOfPoints")), n, "NumberOfPoints of the bodies at step %d" % step)
        same_bits(a["Points/Points"], np.stack([s["x"], s["y"], np.zeros(n)], axis=1), "bodies' points at %d" % step)
        same_bits(a["PointData/radius"][:, 0], s["radius"], "radius at %d" % step)
        same_bits(a["PointData/velocity"], np.stack([s["vx"], s["vy"], np.zeros(n)], axis=1), "velocity at %d" % step)
        equal(a["PointData/type"][:, 0], expected_types(s), "type at %d" % step)
        piece, c = vtp_arrays(files[(step, "chains")])
        m = int(piece.get("NumberOfLines"))
        if m < 50:
            fail("only %d contacts at step %d" % (m, step))
        first = c["CellData/first"][:, 0].astype(int)
        second = c["CellData/second"][:, 0].astype(int)
        ends = c["Points/Points"].reshape(m, 2, 3)
        same_bits(ends[:, 0, 0], s["x"][first], "chain start x at %d" % step)
        same_bits(ends[:, 0, 1], s["y"][first], "chain start y at %d" % step)
        # The end is the second body's nearest image: its centre, shifted by a whole box in x.
        shift = (ends[:, 1, 0] - s["x"][second]) / args.lx
        if (np.abs(shift - np.round(shift)) > 1e-9).any() or (np.abs(ends[:, 1, 1] - s["y"][second]) > 1e-12).any():
            fail("a chain does not end at its second body (or an image of it) at step %d" % step)
        length = np.hypot(ends[:, 1, 0] - ends[:, 0, 0], ends[:, 1, 1] - ends[:, 0, 1])
        if (length > s["radius"][first] + s["radius"][second]).any():
            fail("a chain joins bodies that do not touch at step %d" % step)
        same_bits(c["CellData/abs_normal_force"][:, 0], np.abs(c["CellData/normal_force"][:, 0]), "|f_n|")
        print("pvd: step %d equals the replayed state: %d bodies bit for bit, %d contacts between touching bodies"
              % (step, n, m))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("format", choices=("gsd", "h5md", "pvd"))
    p.add_argument("file")
    p.add_argument("--steps", required=True, type=lambda t: [int(k) for k in t.split(",")])
    p.add_argument("--lx", type=float, required=True)
    p.add_argument("--ly", type=float, required=True)
    p.add_argument("--dt", type=float, required=True)
    p.add_argument("--state", action="append", default=[], help="STEP=PATH of a replayed state")
    args = p.parse_args()
    states = {}
    for spec in args.state:
        step, path = spec.split("=", 1)
        states[int(step)] = read_state(path)
        if states[int(step)]["step"] != int(step):
            fail("%s holds step %d, not %s" % (path, states[int(step)]["step"], step))
    if len(states) < 2:
        fail("give at least two replayed states")
    {"gsd": check_gsd, "h5md": check_h5md, "pvd": check_pvd}[args.format](args, states)


if __name__ == "__main__":
    main()
