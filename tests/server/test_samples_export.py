"""A recording's samples at full rate as CSV and Parquet: every step, the recorded
numbers to the last bit, SI units in the column names, and no temporary file left."""

from __future__ import annotations

import csv
import glob
import io
import tempfile

import numpy as np
import pyarrow.parquet as pq
import pytest

from vgc_core.recording import Recording

from .conftest import settle, wait_status


@pytest.fixture
def server(module_server):
    yield module_server
    settle(module_server)


def test_samples_come_out_whole_as_csv_and_parquet(server):
    with server.client() as c:
        t = c.post("/api/trials", json={"path": {"kind": "circle"}, "controller": "vg",
                                       "duration_s": 0.3}).json()  # fmt: skip
        done = wait_status(c, t["id"])
        name = done["recording"]
        with Recording.open(server.recordings / name) as rec:
            block = rec.state()
        leftovers = set(glob.glob(f"{tempfile.gettempdir()}/vgc-samples-*"))
        r = c.get(f"/api/recordings/{name}/samples.csv")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        assert name[:-5] + ".csv" in r.headers["content-disposition"]
        rows = list(csv.DictReader(io.StringIO(r.text)))
        assert len(rows) == len(block) == done["result"]["steps"] == 300
        assert {
            "t_s",
            "x_actual_x_m",
            "x_desired_z_m",
            "rods_actual_5_m",
            "voltage_0_V",
            "config_3_rad",
            "lambda_norm",
            "kp",
            "kd",
            "S_m2",
            "S_osc_m2",
        } <= set(rows[0])
        assert [float(x["t_s"]) for x in rows] == list(block.t)
        assert [float(x["x_actual_y_m"]) for x in rows] == list(block.x_actual[:, 1])
        assert [float(x["voltage_5_V"]) for x in rows] == list(block.voltage[:, 5])
        table = pq.read_table(io.BytesIO(c.get(f"/api/recordings/{name}/samples.parquet")
                                         .content))  # fmt: skip
        assert table.num_rows == 300
        np.testing.assert_array_equal(table.column("kp").to_numpy(), block.kp)
        s = table.column("S_m2").to_numpy()
        assert np.array_equal(np.isnan(s), np.isnan(block.S))
        assert set(glob.glob(f"{tempfile.gettempdir()}/vgc-samples-*")) <= leftovers
        assert c.get(f"/api/recordings/{name}/samples.xlsx").status_code == 422
        assert c.get("/api/recordings/none.mcap/samples.csv").status_code == 404
