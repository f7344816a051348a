#!/usr/bin/python3
"""The Python module against the CLI it wraps: states equal `dragsim replay` bit for bit,
events have the counts `dragsim inspect` prints (also on a killed-and-resumed run and on a
truncated stream), chains equal the live run's frames, fields equal `dragsim fields`, runs
started from Python equal runs started by the CLI, and bad input is a Python exception.

Run by ctest (tests/CMakeLists.txt) with DRAGSIM_BINARY, PYTHONPATH=BUILD/python and
HDF5_PLUGIN_PATH (h5py reads the zstd-compressed checkpoints through the project's plugin).
"""
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import warnings

import h5py
import numpy as np

import dragsim

BIN = os.environ["DRAGSIM_BINARY"]
SOURCE = os.environ["DRAGSIM_SOURCE_DIR"]
DEMO = os.path.join(SOURCE, "scenarios", "demo.toml")
# A small scene that runs in a fraction of a second: the demo in a 40 x 30 box.
SMALL = ["box.lx=40", "box.ly=30", "tracer.diameter=6", "tracer.force=1", "output.checkpoint_every=250",
         "output.force_chain_every=100"]


def cli(*args, check=True):
    p = subprocess.run([BIN, *args], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"dragsim {' '.join(args)} exited {p.returncode}: {p.stderr}")
    return p


def run_cli(out, steps=900, extra=()):
    sets = [a for s in list(SMALL) + list(extra) for a in ("--set", s)]
    cli("run", DEMO, "--out", out, "--quiet", "--steps", str(steps), *sets)


def inspect_counts(path):
    """The counts `dragsim inspect` prints for an event stream (it exits 1 on a damaged tail)."""
    text = cli("inspect", path, check=False).stdout
    m = re.search(r"events:\s+(\d+) \(contact begin (\d+), end (\d+), tracer samples (\d+), digests (\d+), "
                  r"force chains (\d+)\)", text)
    if not m:
        raise AssertionError("inspect printed no event counts:\n" + text)
    total, begin, end, tracer, digest, chains = map(int, m.groups())
    return total, {"contact_begin": begin, "contact_end": end, "tracer": tracer, "digest": digest,
                   "chains": chains}


class Module(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.root = tempfile.mkdtemp(prefix="dragsim_python_")
        cls.run_dir = os.path.join(cls.root, "run")
        run_cli(cls.run_dir)
        cls.r = dragsim.Run(cls.run_dir)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.root)

    # --- the run's files -------------------------------------------------------------
    def test_summary_scenario_tracer_checkpoints(self):
        r = self.r
        self.assertEqual(r.target_step, 900)
        self.assertEqual(r.checkpoints, [0, 250, 500, 750, 900])
        with open(os.path.join(self.run_dir, "summary.json")) as f:
            self.assertEqual(r.summary, json.load(f))
        # The resolved scenario: the overrides and a default from base.toml.
        self.assertEqual(r.scenario["box"]["lx"], 40.0)
        self.assertEqual(r.scenario["tracer"]["force"], 1.0)
        self.assertEqual(r.scenario["output"]["checkpoint_every"], 250)
        self.assertIsInstance(r.scenario["output"]["events"], bool)
        # tracer.csv by column equals the file parsed by numpy (17 significant digits: exact).
        table = np.genfromtxt(os.path.join(self.run_dir, "tracer.csv"), delimiter=",", names=True)
        t = r.tracer
        self.assertEqual(set(t), set(table.dtype.names))
        for name in table.dtype.names:
            np.testing.assert_array_equal(t[name], table[name], err_msg=name)

    # --- states ------------------------------------------------------------------------
    def assert_state_equals_replay(self, r, step):
        out = os.path.join(self.root, f"replay_{step}.h5")
        printed = cli("replay", r.path, "--step", str(step), "--out", out).stdout
        s = r.state(step)
        self.assertEqual(s.step, step)
        self.assertIn(f"digest {s.digest}", printed)
        with h5py.File(out, "r") as f:
            for name in dragsim.State._ARRAYS:
                stored = f["bodies"][name][()]
                got = getattr(s, name)
                self.assertEqual(got.dtype, stored.dtype, name)
                # Bit for bit: compare the raw bytes, so that -0.0 and NaN payloads count too.
                self.assertEqual(got.tobytes(), stored.tobytes(), f"{name} at step {step}")

    def test_state_equals_dragsim_replay_bitwise(self):
        for step in (0, 250, 333, 900):  # a checkpoint, between checkpoints, the end
            self.assert_state_equals_replay(self.r, step)
        self.assertIsNone(self.r.state(0).pairs)  # no force evaluation at the run's first step
        self.assertGreater(len(self.r.state(333).pairs), 0)

    def test_state_pairs_equal_the_live_force_chain_frames(self):
        # The live run wrote a force-chain frame every 100 steps: the replayed pairs at those
        # steps must be the same pairs with the same force bits.
        frames = dict(self.r.events("chains"))
        self.assertEqual(sorted(frames), list(range(0, 901, 100)))
        for step in (300, 600, 900):
            live = frames[step]
            for replayed in (self.r.state(step).pairs, self.r.chains(step).pairs):
                self.assertEqual(replayed.tobytes(), live.tobytes(), f"step {step}")

    def test_chains_statistics_follow_from_the_pairs(self):
        c = self.r.chains(600)
        st = c.statistics
        fn = np.abs(c.pairs["normal_force"])
        self.assertEqual(st["contacts"], len(c.pairs))
        self.assertAlmostEqual(st["mean_normal_force"], fn.mean(), delta=1e-15 * fn.mean() * len(fn))
        self.assertEqual(int(np.sum(st["force_histogram"])), len(c.pairs))
        # Coordination: contact ends per grain (the tracer's own contacts count on the grains' side).
        grains = c.n - 1
        ends = np.bincount(c.pairs["first"], minlength=c.n) + np.bincount(c.pairs["second"], minlength=c.n)
        self.assertAlmostEqual(st["coordination"], ends[1:].sum() / grains, places=12)
        seg = c.segments
        lengths = np.hypot(*(seg[:, 1] - seg[:, 0]).T)
        reach = c.radius[c.pairs["first"]] + c.radius[c.pairs["second"]]
        self.assertTrue(np.all(lengths <= reach), "every segment joins two touching centres")

    def test_fields_equal_dragsim_fields(self):
        f = self.r.fields(300, 900, every=100, half_width=10)
        self.assertEqual(f.samples, 7)
        self.assertEqual(f.side, 10)
        copy = os.path.join(self.root, "fields_copy")
        shutil.copytree(self.run_dir, copy)
        cli("fields", copy, "--from", "300", "--to", "900", "--every", "100", "--half-width", "10")
        with h5py.File(os.path.join(copy, "fields", "fields_300_900.h5"), "r") as h:
            names = [n for n in h if isinstance(h[n], h5py.Dataset) and h[n].ndim == 2]
            self.assertGreaterEqual(len(names), 10, names)
            for name in names:
                np.testing.assert_array_equal(getattr(f, name), h[name][()], err_msg=name)

    # --- events ------------------------------------------------------------------------
    def test_events_have_the_counts_inspect_prints(self):
        total, counts = inspect_counts(self.r.events_path)
        ev = self.r.events()
        self.assertEqual(ev.tail, "clean")
        self.assertEqual(ev.counts(), counts)
        self.assertEqual(sum(counts.values()), total)
        # Filters: by kind and by step, inclusive at both ends.
        begins = ev.contact_begin
        window = self.r.events("contact_begin", start=100, stop=400)
        np.testing.assert_array_equal(window, begins[(begins["step"] >= 100) & (begins["step"] <= 400)])
        self.assertEqual([s for s, _ in self.r.events("chains", start=200, stop=400)], [200, 300, 400])
        # The tracer samples equal tracer.csv's rows at the same steps.
        t = self.r.tracer
        samples = ev.tracer
        rows = np.searchsorted(t["step"], samples["step"])
        for c in ("x", "y", "vx", "vy", "fx_contact", "fy_contact", "omega"):
            np.testing.assert_array_equal(samples[c], t[c][rows], err_msg=c)
        # Digest events: the checkpoints' digests.
        for step, digest in ev.digest:
            self.assertEqual(f"{int(digest):016x}", self.r.state(int(step)).digest)
        with self.assertRaises(dragsim.InputError):
            self.r.events("contacts")

    def test_events_of_a_killed_and_resumed_run(self):
        d = os.path.join(self.root, "killed")
        sets = [a for s in SMALL + ["output.checkpoint_every=200"] for a in ("--set", s)]
        p = subprocess.Popen([BIN, "run", DEMO, "--out", d, "--quiet", "--steps", "20000", *sets],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # Kill it once it has written a few checkpoints, mid-run.
        deadline = time.time() + 60
        while time.time() < deadline and not os.path.exists(os.path.join(d, "checkpoints", "step_000000001000.h5")):
            time.sleep(0.01)
        p.send_signal(signal.SIGKILL)
        p.wait()
        self.assertFalse(os.path.exists(os.path.join(d, "summary.json")), "the kill must land mid-run")
        cli("resume", d, "--quiet")
        r = dragsim.Run(d)
        total, counts = inspect_counts(r.events_path)
        self.assertEqual(r.events().counts(), counts)
        # And the resumed run's events equal an unbroken run's.
        unbroken = os.path.join(self.root, "unbroken")
        run_cli(unbroken, steps=20000, extra=["output.checkpoint_every=200"])
        a, b = r.events(), dragsim.Run(unbroken).events()
        for kind in ("contact_begin", "contact_end", "tracer", "digest"):
            self.assertEqual(getattr(a, kind).tobytes(), getattr(b, kind).tobytes(), kind)

    def test_events_of_a_truncated_stream_are_its_valid_prefix(self):
        d = os.path.join(self.root, "truncated")
        shutil.copytree(self.run_dir, d)
        stream = os.path.join(d, "events", "events.dse")
        size = os.path.getsize(stream)
        with open(stream, "r+b") as f:
            f.truncate(size - size // 3)
        r = dragsim.Run(d)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ev = r.events()
        self.assertEqual(ev.tail, "truncated")
        self.assertTrue(any(issubclass(w.category, dragsim.TruncatedStreamWarning) for w in caught))
        total, counts = inspect_counts(stream)
        self.assertEqual(ev.counts(), counts)
        self.assertLess(ev.valid_bytes, ev.file_bytes)
        # The prefix is the whole run's events up to where the stream was cut.
        full = self.r.events()
        for kind in ("contact_begin", "contact_end", "tracer", "digest"):
            got = getattr(ev, kind)
            self.assertEqual(got.tobytes(), getattr(full, kind)[:len(got)].tobytes(), kind)
        self.assertLess(len(ev.tracer), len(full.tracer))

    # --- runs from Python ----------------------------------------------------------------
    def test_run_from_python_equals_the_cli(self):
        out = os.path.join(self.root, "from_python")
        sets = dict(s.split("=") for s in SMALL)
        sets = {k: (float(v) if "." in v else int(v)) for k, v in sets.items()}
        r = dragsim.run(DEMO, out, steps=900, set=sets, quiet=True)
        self.assertIsInstance(r, dragsim.Run)
        self.assertEqual(r.summary["state_digest"], self.r.summary["state_digest"])
        self.assertEqual(r.state(900).digest, self.r.state(900).digest)
        r2 = dragsim.run("demo", os.path.join(self.root, "by_name"), steps=10, set={"box.lx": 40, "box.ly": 30,
                                                                                  "tracer.diameter": 6}, quiet=True)
        self.assertEqual(r2.target_step, 10)

    # --- bad input ---------------------------------------------------------------------
    def test_bad_input_raises_python_exceptions_with_the_message(self):
        with self.assertRaisesRegex(dragsim.InputError, "does not exist"):
            dragsim.Run(os.path.join(self.root, "missing"))
        with self.assertRaisesRegex(dragsim.InputError, "beyond the run's last step 900"):
            self.r.state(901)
        with self.assertRaisesRegex(dragsim.ScenarioError, "box.nope"):
            dragsim.run(DEMO, os.path.join(self.root, "bad_key"), steps=10, set={"box.nope": 1})
        with self.assertRaisesRegex(dragsim.ScenarioError, "phi"):
            dragsim.run(DEMO, os.path.join(self.root, "bad_value"), steps=10, set={"grains.phi": 1.5})
        # A damaged checkpoint: one flipped byte inside the file.
        d = os.path.join(self.root, "damaged")
        shutil.copytree(self.run_dir, d)
        ckpt = os.path.join(d, "checkpoints", "step_000000000250.h5")
        with open(ckpt, "r+b") as f:
            f.seek(os.path.getsize(ckpt) // 2)
            byte = f.read(1)
            f.seek(-1, os.SEEK_CUR)
            f.write(bytes([byte[0] ^ 0xFF]))
        with self.assertRaisesRegex(dragsim.InputError, "step_000000000250"):
            dragsim.Run(d).state(300)
        # A file that is not an event stream at all.
        with open(os.path.join(d, "events", "events.dse"), "wb") as f:
            f.write(b"not a stream")
        with self.assertRaises(dragsim.EventStreamError):
            dragsim.Run(d).events()
        # A damaged scenario file.
        with open(os.path.join(d, "scenario.toml"), "a") as f:
            f.write("\n[box]\nnope = 3\n")
        with self.assertRaises(dragsim.Error):
            dragsim.Run(d).scenario
        os.remove(os.path.join(d, "tracer.csv"))
        with self.assertRaisesRegex(dragsim.InputError, "tracer.csv"):
            dragsim.Run(d).tracer

    # --- the GIL ----------------------------------------------------------------------------
    def test_the_gil_is_released_while_cpp_works(self):
        # With a switch interval of 2 s, a thread that holds the GIL is not preempted: had the
        # replay held it, the main thread could not count at all between the replaying
        # thread's two marks. Released, the main thread counts all through the call. The
        # replay must outlast the main thread's wake-up: on this VM that took longer than the
        # 249 steps from the class's run (about 10 ms) in one of four tries, so it replays
        # 9999 steps of a run of its own (about 90 ms).
        d = os.path.join(self.root, "gil")
        run_cli(d, steps=10100, extra=["output.checkpoint_every=10000", "output.force_chain_every=0"])
        run = dragsim.Run(d)
        self.assertEqual(run.checkpoints, [0, 10000, 10100])
        marks = {}
        counter = [0]

        def replay():
            marks["start"] = counter[0]
            run.state(9999)  # 9999 steps from the checkpoint at 0
            marks["end"] = counter[0]

        interval = sys.getswitchinterval()
        sys.setswitchinterval(2.0)
        try:
            t = threading.Thread(target=replay)
            t.start()
            while t.is_alive():
                counter[0] += 1
            t.join()
        finally:
            sys.setswitchinterval(interval)
        self.assertGreater(marks["end"] - marks["start"], 1000)

    def test_ctrl_c_works_again_after_a_failed_run(self):
        # A run that blows up raises RunFailure; dragsim's stop handler must not stay installed.
        with self.assertRaises(dragsim.RunFailure):
            dragsim.run(DEMO, os.path.join(self.root, "blows_up"), steps=2000, quiet=True,
                        set=dict([s.split("=") for s in SMALL[:3]] + [("run.dt", "0.3")]))
        with self.assertRaises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)

    def test_calls_from_several_threads_take_turns_and_agree(self):
        # libhdf5 is not thread-safe: the module serialises its C++ work. Four threads at
        # once must give what one thread gives, and the engine's thread count changes no bit.
        steps = (333, 749, 512, 900)
        alone = {k: self.r.state(k).digest for k in steps}
        got = {}
        threads = [threading.Thread(target=lambda k=k: got.__setitem__(k, self.r.state(k, threads=2).digest))
                   for k in steps]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(got, alone)


class Examples(unittest.TestCase):
    """tools/examples/ run on a small run (as CI runs them) and write their pictures."""

    def test_examples_run_and_draw(self):
        root = tempfile.mkdtemp(prefix="dragsim_examples_")
        try:
            d = os.path.join(root, "run")
            run_cli(d, steps=4000)
            env = dict(os.environ)
            for script, args, expect in (
                    ("force_chains.py", ["--step", "3000"], r"step 3000: (\d+) contacts"),
                    ("contact_lifetimes.py", [], r"(\d+) complete lifetimes")):
                png = os.path.join(root, script.replace(".py", ".png"))
                p = subprocess.run(["/usr/bin/python3", os.path.join(SOURCE, "tools", "examples", script), d,
                                    *args, "--out", png], capture_output=True, text=True, env=env)
                self.assertEqual(p.returncode, 0, p.stderr)
                m = re.search(expect, p.stdout)
                self.assertIsNotNone(m, p.stdout)
                self.assertGreater(int(m.group(1)), 0, p.stdout)
                with open(png, "rb") as f:
                    self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")
            # The example's pairing agrees with the events themselves: every end closes a begin.
            ev = dragsim.Run(d).events()
            sys_path = os.path.join(SOURCE, "tools", "examples")
            import importlib.util
            spec = importlib.util.spec_from_file_location("contact_lifetimes", os.path.join(sys_path, "contact_lifetimes.py"))
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
            rows, still_open = mod.lifetimes(ev)
            self.assertEqual(len(rows), len(ev.contact_end))
            self.assertEqual(len(rows) + still_open, len(ev.contact_begin))
            self.assertTrue(np.all(rows[:, 3] > rows[:, 2]))
        finally:
            shutil.rmtree(root)


if __name__ == "__main__":
    unittest.main()
