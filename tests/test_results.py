"""fingersim.results: the CSV writers of the studies."""

import numpy as np

from fingersim.results import write_csv, write_rows


def test_write_rows_formats_floats_and_keeps_the_rest(tmp_path):
    rows = [{"name": "a", "x": 1 / 3, "n": 2, "y": np.float64(2.5e-7)}, {"name": "b", "x": 1.0, "n": 0, "y": 0.1}]
    write_rows(tmp_path / "r.csv", rows, ["name", "x", "n", "y"])
    assert (tmp_path / "r.csv").read_text() == "name,x,n,y\na,0.3333333333,2,2.5e-07\nb,1,0,0.1\n"
    write_rows(tmp_path / "s.csv", iter(rows), ["x", "name"], float_format=".3g")
    assert (tmp_path / "s.csv").read_text() == "x,name\n0.333,a\n1,b\n"


def test_write_csv_round_trips_doubles(tmp_path):
    t = np.linspace(0.0, 1.0, 7)
    write_csv(tmp_path / "c.csv", {"time": t, "y": np.sin(t)})
    back = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "c.csv").read_text().split("\n")[0] == "time,y"
    assert np.array_equal(back[:, 0], t) and np.array_equal(back[:, 1], np.sin(t))
