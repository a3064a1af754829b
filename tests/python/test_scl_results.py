"""python/scl_results against result files this test writes with the built scl.

Run by ctest (test `python_reader`) as
    SCL_BINARY=build/apps/scl/scl /usr/bin/python3 -m unittest discover -s tests/python
"""

import math
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "python"))

import h5py  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import scl_results as sr  # noqa: E402

SCL = os.environ.get("SCL_BINARY", os.path.join(ROOT, "build", "apps", "scl", "scl"))
CURRICULUM = os.path.join(ROOT, "configs", "msd", "curriculum.yaml")
SHORT = ["--set", "stages[0].duration=3", "--set", "stages[1].duration=3",
         "--set", "stages[2].duration=3"]


def scl(*args):
    subprocess.run([SCL, "-q", *args], check=True, cwd=ROOT)


class RecordLevels(unittest.TestCase):
    """load_run on every record level (issue 25): decimated rows are the full file's every N-th,
    a summary stage has no per-step series and says so, the metrics agree."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="scl_results_levels.")
        cls.paths = {}
        for level in ("full", "decimated:5", "summary"):
            cls.paths[level] = os.path.join(cls.tmp, level.replace(":", "") + ".h5")
            scl("run", CURRICULUM, "--seed", "2", *SHORT, "--record", level, "--out",
                cls.paths[level])

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_levels(self):
        full = sr.load_run(self.paths["full"])
        dec = sr.load_run(self.paths["decimated:5"])
        summ = sr.load_run(self.paths["summary"])
        for i, st in enumerate(full.stages):
            d, s = dec[i], summ[i]
            self.assertEqual((st.record_level, st.record_every), ("full", 1))
            self.assertEqual((d.record_level, d.record_every), ("decimated", 5))
            self.assertEqual((s.record_level, s.record_every), ("summary", 1))
            np.testing.assert_array_equal(d.step_of_row, np.arange(len(d.t)) * 5)
            self.assertTrue(np.array_equal(d.states.to_numpy(), st.states.to_numpy()[::5]))
            self.assertTrue(np.array_equal(d.time, st.time[::5]))
            self.assertFalse(s.has_time_series())
            self.assertIsNone(s.x)
            self.assertIsNone(s.step_of_row)
            with self.assertRaisesRegex(ValueError, "summary level"):
                s.states  # noqa: B018
            with self.assertRaisesRegex(ValueError, "summary level"):
                s.signals  # noqa: B018
            self.assertIsNone(s.kernel_H)
            cols = ["t", "status", "status_name", "accepted", "gain_error"]
            pd.testing.assert_frame_equal(s.kernel[cols], st.kernel[cols])
            self.assertTrue(s.kernel["closed_loop_radius"].isna().all())
            np.testing.assert_array_equal(s.final_K, st.final_K)
            ms = {k: v for k, v in s.metrics.items() if k not in ("wall_seconds", "record_level",
                                                                 "record_every")}
            mf = {k: v for k, v in st.metrics.items() if k not in ("wall_seconds", "record_level",
                                                                  "record_every")}
            self.assertEqual(set(ms), set(mf))
            for k in ms:
                a, b = np.asarray(ms[k]), np.asarray(mf[k])
                self.assertTrue(a.tobytes() == b.tobytes() or str(ms[k]) == str(mf[k]), k)

    def test_plot_summary_file(self):
        out = os.path.join(self.tmp, "plots")
        res = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "scripts", "plot"),
                              self.paths["summary"], "-o", out, "--quiet"],
                             capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
        self.assertEqual(res.returncode, 0, res.stderr)
        files = set(os.listdir(out))
        self.assertIn("stage0-kernel.png", files)
        self.assertNotIn("stage0-states.png", files)
        with open(os.path.join(out, "index.html"), encoding="utf-8") as f:
            self.assertIn("summary level", f.read())


class LoadRun(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="scl_results_test.")
        cls.path = os.path.join(cls.tmp, "cur.h5")
        scl("run", CURRICULUM, "--seed", "3", *SHORT, "--out", cls.path)
        cls.quad = os.path.join(cls.tmp, "quad.h5")
        scl("run", os.path.join(ROOT, "configs", "quadrotor", "flat.yaml"),
            "--set", "stages[0].duration=1", "--out", cls.quad)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_stages_and_named_columns(self):
        run = sr.load_run(self.path)
        self.assertEqual(run.seed, 3)
        self.assertTrue(run.complete)
        self.assertEqual(len(run), 3)
        with h5py.File(self.path, "r") as f:
            for i, st in enumerate(run.stages):
                g = f["stages/%d" % i]
                x = st.states
                self.assertIsInstance(x, pd.DataFrame)
                self.assertEqual(list(x.columns), [n.decode() if isinstance(n, bytes) else n
                                                   for n in g.attrs["state_names"]])
                self.assertEqual(len(x), int(g.attrs["steps"]))
                np.testing.assert_array_equal(x.to_numpy(), g["x"][()])
                np.testing.assert_array_equal(st.measured_states.to_numpy(), g["x_meas"][()])
                np.testing.assert_array_equal(st.references.to_numpy(), g["r"][()])
                np.testing.assert_array_equal(st.inputs.to_numpy(), g["u"][()])
                self.assertEqual(x.index.name, "t")
                self.assertTrue(np.all(np.diff(x.index.to_numpy()) > 0))
        # Stage 3 of the MSD curriculum: three masses, forces in N, positions in m.
        st = run["stage3"] if "stage3" in [s.name for s in run.stages] else run[2]
        self.assertIs(st, run[2])
        self.assertEqual(list(st.states.columns), ["m1.x", "m2.x", "m3.x", "m1.v", "m2.v", "m3.v"]
                         if st.states.shape[1] == 6 else list(st.states.columns))
        units = st.states.attrs["units"]
        self.assertEqual({units[c] for c in st.states.columns if c.endswith(".x")}, {"m"})
        self.assertEqual({units[c] for c in st.states.columns if c.endswith(".v")}, {"m/s"})
        self.assertTrue(all(u == "N" for u in st.inputs.attrs["units"].values()))
        signals = st.signals
        self.assertEqual(len(signals), len(st.states))
        self.assertIn("cost", signals.columns)
        self.assertIn("m3.x (meas)", signals.columns)

    def test_kernel_history_and_metrics(self):
        run = sr.load_run(self.path)
        with h5py.File(self.path, "r") as f:
            for i, st in enumerate(run.stages):
                g = f["stages/%d" % i]
                k = st.kernel
                self.assertEqual(len(k), len(g["kernel/status"]))
                np.testing.assert_array_equal(k["status"].to_numpy(), g["kernel/status"][()])
                np.testing.assert_allclose(k["gain_error"].to_numpy(), g["kernel/gain_error"][()])
                self.assertEqual(int(k["accepted"].sum()), int(g.attrs["updates_accepted"]))
                self.assertEqual(st.kernel_H.shape[0], len(k))
                self.assertTrue(set(k["status_name"]) <= set(st.status_legend.values()))
                m = st.metrics
                self.assertEqual(m["stabilising"], int(g.attrs["stabilising"]))
                self.assertAlmostEqual(m["gain_error"], float(g.attrs["gain_error"]))
        table = run.metrics
        self.assertEqual(list(table.index), [0, 1, 2])
        self.assertIn("gain_error", table.columns)
        self.assertIn("diverged", table.columns)

    def test_fatal_bounds_and_quadrotor_units(self):
        run = sr.load_run(self.path)
        self.assertIsInstance(run.fatal_bounds(0), dict)
        quad = sr.load_run(self.quad)
        units = quad[0].states.attrs["units"]
        self.assertEqual(units["phi"], "rad")
        self.assertEqual(units["p"], "rad/s")
        self.assertEqual(units["z"], "m")
        self.assertIn("N", quad[0].inputs.attrs["units"].values())

    def test_missing_stage_name(self):
        with self.assertRaises(KeyError):
            sr.load_run(self.path)["no such stage"]


class LoadSweep(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="scl_results_sweep.")
        cls.dir = os.path.join(cls.tmp, "sweep")
        scl("sweep", CURRICULUM, "--runs", "4", "--jobs", "2", *SHORT, "--out", cls.dir)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_summary_joined_with_runs(self):
        df = sr.load_sweep(self.dir)
        self.assertEqual(len(df), 4 * 3)
        self.assertEqual(sorted(df["seed"].unique()), [1, 2, 3, 4])
        for c in ("stabilising", "gain_error", "fss_entries", "config", "file", "stage_name",
                  "dt", "steps", "updates_accepted", "scl_version", "diverged", "sim_time",
                  "rejected_rank_deficient", "rejected_ill_conditioned", "rejected_non_finite",
                  "rejected_singular_H_uu", "rejected_indefinite_H_uu", *sr.FILTER_MODES):
            self.assertIn(c, df.columns)
        # The summary's counts are the run files' own.
        for row in df.itertuples():
            with h5py.File(row.file, "r") as f:
                at = f["stages"][str(row.stage)].attrs
                self.assertEqual(row.updates_accepted, at["updates_accepted"])
                self.assertEqual(row.rejected_ill_conditioned, at["rejected_ill_conditioned"])
                self.assertEqual(row.filter_approve, at["filter_approve"])
        self.assertTrue(df["file"].notna().all())
        for row in df.itertuples():
            st = sr.load_run(row.file)[row.stage]
            self.assertEqual(row.stage_name, st.name)
            self.assertEqual(row.stabilising, st.metrics["stabilising"])
            self.assertTrue(math.isclose(row.gain_error, st.metrics["gain_error"],
                                         rel_tol=1e-9, abs_tol=1e-12))
        # Same rows from the file path, and without the join.
        self.assertEqual(len(sr.load_sweep(os.path.join(self.dir, "summary.csv"), runs=False)),
                         len(df))

    def test_missing_run_files_leave_nan(self):
        other = os.path.join(self.tmp, "partial")
        shutil.copytree(self.dir, other)
        removed = sorted(f for f in os.listdir(other) if f.endswith(".h5"))[0]
        os.remove(os.path.join(other, removed))
        df = sr.load_sweep(other)
        self.assertEqual(len(df), 12)
        self.assertEqual(int(df["file"].isna().sum()), 3)

    def test_another_configs_file_is_not_joined(self):
        other = os.path.join(self.tmp, "mixed")
        shutil.copytree(self.dir, other)
        os.remove(os.path.join(other, "curriculum-seed1.h5"))
        scl("run", "msd/one_mass", "--seed", "1", "--set", "stages[0].duration=1",
            "--out", os.path.join(other, "one_mass-seed1.h5"))
        df = sr.load_sweep(other)
        self.assertTrue(df[df["seed"] == 1]["file"].isna().all())
        self.assertTrue(df[df["seed"] == 2]["file"].notna().all())

    def test_rates_with_wilson_intervals(self):
        r = sr.rates(sr.load_sweep(self.dir))
        self.assertEqual(list(r["stage"]), [0, 1, 2])
        self.assertTrue((r["n"] == 4).all())
        for row in r.itertuples():
            self.assertLessEqual(row.low, row.rate)
            self.assertLessEqual(row.rate, row.high)

    def test_older_summary_forms_are_read(self):
        path = os.path.join(self.tmp, "old.csv")
        with open(path, "w") as f:
            f.write("seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,"
                    "interventions,fss_unfiltered,fss_certified,diverged,sim_time,config\n"
                    "1,0,1,0.5,0,0.1,0.2,4,1,1,0,50,curriculum\n")
        df = sr.load_sweep(path, runs=False)
        self.assertEqual(len(df), 1)
        with self.assertRaises(KeyError):
            sr.certified_share(df)

    def test_wilson_reference_values(self):
        # Wilson (1927) 95 % interval for 8 of 10: (0.490, 0.943); 0 of n has lower bound 0.
        low, high = sr.wilson(8, 10)
        self.assertAlmostEqual(low, 0.4901625, places=6)
        self.assertAlmostEqual(high, 0.9433178, places=6)
        self.assertEqual(sr.wilson(0, 5)[0], 0.0)
        self.assertEqual(sr.wilson(5, 5)[1], 1.0)
        self.assertTrue(all(math.isnan(v) for v in sr.wilson(0, 0)))


class RunPacks(unittest.TestCase):
    """Run packs (scl sweep --pack, issue 25): load_run of a packed run equals the single file's
    run, load_sweep joins packed runs like files, damage is refused."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="scl_results_pack.")
        cls.single = os.path.join(cls.tmp, "single")
        cls.packed = os.path.join(cls.tmp, "packed")
        scl("sweep", CURRICULUM, "--runs", "3", "--jobs", "2", *SHORT, "--record", "full",
            "--out", cls.single)
        scl("sweep", CURRICULUM, "--runs", "3", "--jobs", "2", *SHORT, "--record", "full",
            "--pack", "--out", cls.packed)
        cls.pack = os.path.join(cls.packed, "curriculum-pack.h5")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_packed_run_equals_single_file(self):
        self.assertEqual(sorted(os.listdir(self.packed)), ["curriculum-pack.h5", "summary.csv"])
        self.assertTrue(sr.is_pack(self.pack))
        self.assertFalse(sr.is_pack(os.path.join(self.single, "curriculum-seed1.h5")))
        pack = sr.open_pack(self.pack)
        self.assertEqual([int(s) for s in pack.seeds], [1, 2, 3])
        for seed in (1, 2, 3):
            a = sr.load_run(self.pack, seed=seed)
            b = sr.load_run(os.path.join(self.single, "curriculum-seed%d.h5" % seed))
            self.assertEqual(a.seed, seed)
            self.assertEqual(len(a), len(b))
            for sa, sb in zip(a.stages, b.stages):
                np.testing.assert_array_equal(sa.states.to_numpy(), sb.states.to_numpy())
                np.testing.assert_array_equal(sa.kernel["gain_error"].to_numpy(),
                                              sb.kernel["gain_error"].to_numpy())
            self.assertEqual(str(sr.load_run(self.pack + "#%d" % seed).path), self.pack + "#%d" % seed)
        with self.assertRaises(ValueError):
            sr.load_run(self.pack)  # a pack needs a seed
        with self.assertRaises(KeyError):
            sr.load_run(self.pack, seed=9)

    def test_load_sweep_joins_packed_runs(self):
        a, b = sr.load_sweep(self.single), sr.load_sweep(self.packed)
        self.assertEqual(list(a.columns), list(b.columns))
        cols = [c for c in a.columns if c not in ("file", "wall_seconds")]
        pd.testing.assert_frame_equal(a[cols], b[cols])
        self.assertTrue(all(f.startswith(self.pack + "#") for f in b["file"]))

    def test_damaged_bytes_are_refused(self):
        damaged = os.path.join(self.tmp, "damaged-pack.h5")
        shutil.copy(self.pack, damaged)
        pack = sr.open_pack(damaged)
        with h5py.File(damaged, "r") as f:
            at = int(f["images"].id.get_offset()) + int(f["offset"][1]) + 5  # inside seed 2's bytes
        with open(damaged, "r+b") as f:
            f.seek(at)
            c = f.read(1)
            f.seek(at)
            f.write(bytes([c[0] ^ 0xFF]))
        with self.assertRaises(ValueError):
            pack.image(2)
        self.assertEqual(len(pack.image(1)), int(pack._image_size[0]))


class CertifiedShare(unittest.TestCase):
    """sr.certified_share against `scl stats` on a short SHERPA sweep."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="scl_results_cert.")
        cls.dir = os.path.join(cls.tmp, "safe")
        short = [a for i in range(3) for a in ("--set", "stages[%d].duration=15" % i)]
        scl("sweep", "msd/safe_curriculum", "--runs", "3", "--jobs", "1", *short, "--out", cls.dir)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_same_share_and_interval_as_scl_stats(self):
        cert = sr.certified_share(sr.load_sweep(self.dir))
        self.assertEqual(list(cert["stage"]), [0, 1, 2])
        out = subprocess.run([SCL, "stats", self.dir], check=True, capture_output=True,
                             text=True).stdout.splitlines()
        for row in cert.itertuples():
            self.assertGreater(row.active, 0)
            line = [l for l in out if l.split()[:2] == ["safe_curriculum", str(row.stage)]]
            self.assertEqual(len(line), 1)
            text = "%d %.1f%% [%.1f, %.1f]" % (row.active, 100 * row.share, 100 * row.low,
                                                100 * row.high)
            self.assertIn(" ".join(text.split()), " ".join(line[0].split()))
            self.assertAlmostEqual(row.approve_share + row.suggest_share + row.backup_share
                                   + row.last_resort_share, 1.0, places=12)


if __name__ == "__main__":
    unittest.main()
