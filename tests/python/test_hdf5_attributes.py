"""The self-describing attributes of scl's result files (docs/results.md, "HDF5 layout"), checked on files
the built scl writes: column names and units on the time series, rows/columns on the kernel,
kernel/status's legend, the cost's definition."""

import os
import shutil
import subprocess
import sys
import tempfile
import unittest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "python"))

import h5py  # noqa: E402

import scl_results as sr  # noqa: E402

SCL = os.environ.get("SCL_BINARY", os.path.join(ROOT, "build", "apps", "scl", "scl"))


def names(v):
    return [x.decode() if isinstance(x, bytes) else str(x) for x in v]


def text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


class Attributes(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="scl_attr_test.")
        cls.msd = os.path.join(cls.tmp, "msd.h5")
        cls.quad = os.path.join(cls.tmp, "quad.h5")
        short = ["--set", "stages[0].duration=2", "--set", "stages[1].duration=2",
                 "--set", "stages[2].duration=2"]
        subprocess.run([SCL, "-q", "run", os.path.join(ROOT, "configs", "msd", "curriculum.yaml"),
                        *short, "--out", cls.msd], check=True)
        subprocess.run([SCL, "-q", "run", "quadrotor/flat", "--set", "stages[0].duration=1",
                        "--out", cls.quad], check=True)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def check_series(self, g):
        pairs = {"x": "state_names", "x_meas": "state_names", "r": "reference_names",
                 "u": "input_names", "u_agent": "input_names"}
        for key, attr in pairs.items():
            d = g[key]
            self.assertEqual(names(d.attrs["columns"]), names(g.attrs[attr]), key)
            self.assertEqual(len(names(d.attrs["units"])), d.shape[1], key)
        self.assertEqual(text(g["t"].attrs["units"]), "s")
        self.assertEqual(text(g["kernel/t"].attrs["units"]), "s")
        kn = names(g.attrs["kernel_names"])
        self.assertEqual(names(g["kernel/H"].attrs["rows"]), kn)
        self.assertEqual(names(g["kernel/H"].attrs["columns"]), kn)
        self.assertEqual(names(g["kernel/K"].attrs["rows"]), names(g.attrs["agent_input_names"]))
        self.assertEqual(names(g["kernel/K"].attrs["columns"]),
                         names(g.attrs["state_names"]) + names(g.attrs["reference_names"]))
        self.assertEqual(g["kernel/K"].shape[2], len(names(g["kernel/K"].attrs["columns"])))
        legend = names(g["kernel/status"].attrs["legend"])
        self.assertEqual(legend, ["collecting", "accepted", "rank_deficient", "ill_conditioned",
                                  "non_finite", "singular_H_uu", "indefinite_H_uu",
                                  "no_riccati_solution"])
        self.assertTrue(set(g["kernel/status"][()].tolist()) <= set(range(len(legend))))
        definition = text(g["cost"].attrs["definition"])
        self.assertIn("x_meas", definition)
        self.assertIn("saturation", definition)

    def test_msd(self):
        with h5py.File(self.msd, "r") as f:
            for key in f["stages"]:
                g = f["stages"][key]
                self.check_series(g)
                units = dict(zip(names(g["x"].attrs["columns"]), names(g["x"].attrs["units"])))
                for n, u in units.items():
                    self.assertEqual(u, "m" if n.endswith(".x") else "m/s", n)
                self.assertEqual(set(names(g["u"].attrs["units"])), {"N"})
                r = dict(zip(names(g["r"].attrs["columns"]), names(g["r"].attrs["units"])))
                self.assertTrue(r, "no reference")
                for n, u in r.items():
                    self.assertEqual(u, "m/s" if n.endswith(".rate") else "m", n)

    def test_quadrotor(self):
        with h5py.File(self.quad, "r") as f:
            g = f["stages/0"]
            self.check_series(g)
            units = dict(zip(names(g["x"].attrs["columns"]), names(g["x"].attrs["units"])))
            self.assertEqual(units["phi"], "rad")
            self.assertEqual(units["q"], "rad/s")
            self.assertEqual(units["z"], "m")
            self.assertEqual(units["w"], "m/s")
            u = dict(zip(names(g["u"].attrs["columns"]), names(g["u"].attrs["units"])))
            self.assertEqual(u["f_t"], "N")
            self.assertEqual(u["tau_x"], "N·m")

    def test_reader_uses_stored_units_and_legend(self):
        st = sr.load_run(self.quad)[0]
        self.assertEqual(st.states.attrs["units"]["phi"], "rad")
        self.assertEqual(st.status_legend[1], "accepted")


if __name__ == "__main__":
    unittest.main()
