"""dragsim from Python: runs, their exact states by replay, the contact-event stream, force
chains and fields, as numpy arrays.

    import dragsim
    r = dragsim.Run("runs/demo")
    r.summary["tracer"]["V_mean"]        # summary.json as a dict
    s = r.state(5000)                    # the exact state at step 5000, by replay
    s.x, s.y, s.pairs["normal_force"]    # numpy arrays
    ev = r.events("contact_begin", start=1000, stop=2000)

Everything here wraps dragsim's own C++ readers and replay (the compiled `dragsim._core`):
the numbers are the ones `dragsim replay`, `dragsim inspect`, `dragsim chains` and
`dragsim fields` give, bit for bit. The GIL is released while C++ works, so other Python
threads go on meanwhile; the module's own calls take turns (Debian's libhdf5 is the serial
build, not thread-safe), and for the same reason h5py must not be used from another thread
while a dragsim call runs. Errors are exceptions of this module carrying the C++ message (all
derive from `dragsim.Error`).
"""
import json
import os
import sys
import warnings


def _debian_packages():
    """numpy (and h5py, matplotlib) come as Debian packages for Debian's /usr/bin/python3. An
    interpreter of the same Python version without them (a pyenv `python3` on the PATH) may
    use Debian's copies: the compiled module and numpy need only the same CPython 3.x ABI."""
    import glob
    debian = "/usr/lib/python3/dist-packages"
    tag = sys.implementation.cache_tag  # cpython-311: Debian's numpy must be built for this ABI
    if glob.glob(os.path.join(debian, "numpy", "core", f"_multiarray_umath.{tag}-*.so")) and debian not in sys.path:
        sys.path.append(debian)


try:
    import numpy as np
except ImportError:
    _debian_packages()
    try:
        import numpy as np
    except ImportError as e:
        raise ImportError("dragsim needs numpy: use Debian's /usr/bin/python3 with python3-numpy "
                          f"(this is {sys.executable}, Python {sys.version.split()[0]})") from e

from . import _core

__all__ = ["Run", "State", "Events", "Chains", "Fields", "run", "Error", "InputError", "ScenarioError",
           "CheckpointError", "EventStreamError", "RunFailure", "TruncatedStreamWarning", "__version__"]

__version__ = _core.version()


class Error(Exception):
    """Any error dragsim reports."""


class InputError(Error, ValueError):
    """Bad input: a missing or damaged run directory, a step the run never had, a bad window."""


class ScenarioError(InputError):
    """A scenario key that is unknown or a value that is impossible."""


class CheckpointError(Error):
    """A checkpoint file that cannot be read (damaged, truncated, not a checkpoint)."""


class EventStreamError(Error):
    """An event stream that cannot be opened or is not an event stream at all."""


class RunFailure(Error, RuntimeError):
    """A run that failed or was interrupted while running."""


class TruncatedStreamWarning(UserWarning):
    """The event stream's tail is truncated or corrupt: only its valid prefix was read."""


_core._set_error_classes({"Error": Error, "InputError": InputError, "ScenarioError": ScenarioError,
                          "CheckpointError": CheckpointError, "EventStreamError": EventStreamError,
                          "RunFailure": RunFailure})

# One contact change, one tracer sample, one digest, one touching pair: the events' dtypes.
CONTACT_DTYPE = np.dtype([("step", np.int64), ("first", np.uint32), ("second", np.uint32)])
TRACER_DTYPE = np.dtype([("step", np.int64)] + [(c, np.float64) for c in
                        ("time", "x", "y", "vx", "vy", "fx_contact", "fy_contact", "omega")])
DIGEST_DTYPE = np.dtype([("step", np.int64), ("digest", np.uint64)])
PAIR_DTYPE = np.dtype([("first", np.uint32), ("second", np.uint32), ("normal_force", np.float64),
                       ("tangential_force", np.float64)])
EVENT_KINDS = ("contact_begin", "contact_end", "tracer", "digest", "chains")
# Body ids of the walls in contact events (replay/event_stream.hpp).
BOTTOM_WALL_ID = 0xFFFFFFFE
TOP_WALL_ID = 0xFFFFFFFF


def _records(dtype, **columns):
    n = len(next(iter(columns.values())))
    out = np.empty(n, dtype=dtype)
    for name, values in columns.items():
        out[name] = values
    return out


def _pairs(d, prefix):
    return _records(PAIR_DTYPE, first=d[prefix + "first"], second=d[prefix + "second"],
                    normal_force=d[prefix + "normal_force"], tangential_force=d[prefix + "tangential_force"])


class State:
    """The complete state of a run at one step, as numpy arrays indexed by body id (body 0 is
    the tracer when the scene has one).

    Attributes: step, time, digest (the state digest, hex, as `dragsim replay` prints it), box
    (lx, ly), has_tracer, replayed_from (the checkpoint replay started from); per body x, y
    (wrapped into the box), image_x, image_y (periodic images crossed), vx, vy, omega, fx, fy,
    torque (of the last force evaluation), radius, mass; and pairs, a structured array of the
    touching pairs (first, second, normal_force, tangential_force; forces along n, repulsive
    > 0, and t = e_z x n), or None at a step with no force evaluation yet (step 0).
    """

    _ARRAYS = ("x", "y", "image_x", "image_y", "vx", "vy", "omega", "fx", "fy", "torque", "radius", "mass")

    def __init__(self, d):
        for key in ("step", "time", "digest", "box", "has_tracer", "replayed_from") + self._ARRAYS:
            setattr(self, key, d[key])
        self.pairs = _pairs(d, "pair_") if "pair_first" in d else None

    @property
    def n(self):
        return len(self.x)

    def __repr__(self):
        return f"<dragsim.State step {self.step}, {self.n} bodies, digest {self.digest}>"


class Events:
    """The valid prefix of a run's contact-event stream, by kind, as structured arrays.

    contact_begin, contact_end: (step, first, second); walls are BOTTOM_WALL_ID / TOP_WALL_ID.
    tracer: (step, time, x, y, vx, vy, fx_contact, fy_contact, omega).
    digest: (step, digest) as uint64.
    chains: a list of (step, pairs) with pairs a PAIR_DTYPE structured array.
    tail: "clean", "truncated" or "corrupt"; problem: what is wrong with the tail; valid_bytes,
    file_bytes, frames; fingerprint and provenance (JSON text) from the stream's header.
    """

    def __init__(self, d):
        self.tail, self.problem = d["tail"], d["problem"]
        self.valid_bytes, self.file_bytes, self.frames = d["valid_bytes"], d["file_bytes"], d["frames"]
        self.fingerprint, self.provenance = d["fingerprint"], d["provenance"]
        self.contact_begin = _records(CONTACT_DTYPE, step=d["begin_step"], first=d["begin_first"],
                                      second=d["begin_second"])
        self.contact_end = _records(CONTACT_DTYPE, step=d["end_step"], first=d["end_first"],
                                    second=d["end_second"])
        self.tracer = _records(TRACER_DTYPE, step=d["tracer_step"],
                               **{c: d["tracer_" + c] for c in TRACER_DTYPE.names[1:]})
        self.digest = _records(DIGEST_DTYPE, step=d["digest_step"], digest=d["digest_value"])
        offsets = d["chain_offsets"]
        pairs = _pairs(d, "chain_")
        self.chains = [(int(step), pairs[offsets[i]:offsets[i + 1]]) for i, step in enumerate(d["chain_step"])]

    def counts(self):
        """Events of each kind (as `dragsim inspect` counts them)."""
        return {"contact_begin": len(self.contact_begin), "contact_end": len(self.contact_end),
                "tracer": len(self.tracer), "digest": len(self.digest), "chains": len(self.chains)}

    def __repr__(self):
        return f"<dragsim.Events {self.counts()}, tail {self.tail}>"


class Chains(State):
    """The force-chain network at a step (as `dragsim chains`): the State's attributes, with
    `pairs` always present, plus `statistics` (contacts, coordination,
    coordination_without_rattlers, rattler_fraction, mean_normal_force, force_histogram: P(f)
    counts of |f_n|/<|f_n|> in 0.25-wide bins, the last open) and the pairs' end points
    (`segments`: an (n, 2, 2) array, the second end at the minimum image of the first)."""

    def __init__(self, d):
        super().__init__(d)
        self.statistics = d["statistics"]

    @property
    def segments(self):
        i = self.pairs["first"].astype(np.int64)
        j = self.pairs["second"].astype(np.int64)
        lx, ly = self.box
        dx = self.x[j] - self.x[i]
        dy = self.y[j] - self.y[i]
        dx -= lx * np.round(dx / lx)  # periodic in x; in y a touching pair is never half a box apart
        dy -= ly * np.round(dy / ly)  # inside walls, so this changes nothing there
        start = np.stack([self.x[i], self.y[i]], axis=1)
        return np.stack([start, start + np.stack([dx, dy], axis=1)], axis=1)


class Fields:
    """Fields in the tracer frame averaged over a window (as `dragsim fields`): side x side
    maps indexed [iy][ix] over [-half_width, half_width]^2 around the tracer, bins of `bin`
    (in d): number_density, area_fraction, velocity_x, velocity_y (relative to the tracer),
    temperature, kinetic_pressure_xx/yy/xy and contact_pressure_xx/xy/yx/yy (positive in
    compression): the names of the datasets in `dragsim fields`'s HDF5 file. Unvisited bins are NaN for velocity, temperature and kinetic pressure."""

    def __init__(self, d):
        self.__dict__.update(d)

    @property
    def extent(self):
        """(left, right, bottom, top), for matplotlib's imshow(origin="lower")."""
        return (-self.half_width, self.half_width, -self.half_width, self.half_width)


class Run:
    """A run directory (made by `dragsim run`, `resume`, `branch` or `sweep`)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        if not os.path.isdir(self.path):
            raise InputError(f"run directory {self.path} does not exist")
        self.target_step = _core.target_step(self.path)

    @property
    def summary(self):
        """summary.json as a dict, or None before the run has written one. A run stopped by a
        signal writes its summary at the step it reached: compare summary["steps"] with
        target_step."""
        p = os.path.join(self.path, "summary.json")
        if not os.path.exists(p):
            return None
        with open(p) as f:
            return json.load(f)

    @property
    def scenario(self):
        """The run's resolved scenario (every key), as nested dicts by section."""
        return _core.scenario(self.path)

    @property
    def tracer(self):
        """tracer.csv by column: a dict of numpy arrays (step, time, x, y, vx, vy, fx_contact,
        fy_contact, omega, grains_vx, wall_fx, plate_fx)."""
        return _core.tracer(self.path)

    @property
    def checkpoints(self):
        """The steps of the run's checkpoints, ascending."""
        return _core.checkpoint_steps(self.path)

    @property
    def events_path(self):
        return os.path.join(self.path, "events", "events.dse")

    def state(self, step, threads=1):
        """The exact state at `step`, by replay from the nearest checkpoint (a State)."""
        return State(_core.state(self.path, int(step), int(threads)))

    def events(self, kind=None, start=None, stop=None):
        """The event stream's valid prefix, events with start <= step <= stop (inclusive, as
        the CLI's --from/--to). kind None: an Events object with every kind; one of
        EVENT_KINDS: that kind's array (or, for "chains", its list). A truncated or corrupt tail
        is not an error: it is reported by a TruncatedStreamWarning and in Events.tail."""
        if kind is not None and kind not in EVENT_KINDS:
            raise InputError(f"unknown event kind {kind!r}: use one of {', '.join(EVENT_KINDS)}")
        lo = -(2 ** 63) if start is None else int(start)
        hi = 2 ** 63 - 1 if stop is None else int(stop)
        if not os.path.exists(self.events_path):
            raise InputError(f"{self.events_path} does not exist (a run with output.events = false?)")
        ev = Events(_core.events(self.events_path, kind or "", lo, hi))
        if ev.tail != "clean":
            warnings.warn(f"{self.events_path}: {ev.tail} tail, read its valid prefix of {ev.valid_bytes} of "
                          f"{ev.file_bytes} bytes: {ev.problem}", TruncatedStreamWarning, stacklevel=2)
        return ev if kind is None else getattr(ev, kind)

    def chains(self, step, threads=1):
        """The force-chain network at `step` (>= 1), by replay (a Chains)."""
        return Chains(_core.chains(self.path, int(step), int(threads)))

    def fields(self, start, stop, every=100, bin=2.0, half_width=25.0, threads=1, others=()):
        """Fields in the tracer frame over [start, stop] sampled every `every` steps (a
        Fields); `others`: more Run objects or paths of the same scene (an ensemble of seeds)."""
        dirs = [self.path] + [o.path if isinstance(o, Run) else os.fspath(o) for o in others]
        return Fields(_core.fields(dirs, int(start), int(stop), int(every), float(bin), float(half_width),
                                   int(threads)))

    def __repr__(self):
        return f"<dragsim.Run {self.path}, target step {self.target_step}>"


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    return str(v)


def run(scenario, out, steps=None, set=None, threads=None, initial=None, force=False, quiet=False):
    """Starts a run as `dragsim run SCENARIO --out OUT` does, and returns its Run.

    scenario: a TOML path, or a name the installation holds ("demo"); steps, threads: as
    --steps, --threads; set: {"section.key": value} as --set section.key=value; initial: a
    state file as --initial; force: replace an existing output directory; quiet: no progress
    line. Bad input raises InputError/ScenarioError; a failed run RunFailure, and so does one
    stopped by Ctrl-C (at a step, with its checkpoint: `dragsim resume OUT` continues it)."""
    overrides = [f"{k}={_toml_value(v)}" for k, v in (set or {}).items()]
    code = _core.run(os.fspath(scenario), os.fspath(out), -1 if steps is None else int(steps),
                     -1 if threads is None else int(threads), overrides, "" if initial is None else os.fspath(initial),
                     bool(force), bool(quiet))
    if code != 0:
        raise RunFailure(f"dragsim run {scenario} --out {out} ended with exit code {code} (see {out}/log.txt)")
    return Run(out)
