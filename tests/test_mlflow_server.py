"""``mlflow server`` on the gearml store: the runs, metrics and champion are visible through the REST API.

Trains one model on the synthetic example dataset into a temporary SQLite store, starts
``mlflow server --host 127.0.0.1 --port <free port> --backend-store-uri <store>``, queries the REST API
(experiments/get-by-name, runs/search, metrics/get-history, registered-models/alias) and stops it.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
import urllib.error
import urllib.parse
import urllib.request

import pytest
from factories import example_config, example_dataset

from gearml.learning.schema import config_from_dict
from gearml.train import train

START_TIMEOUT_S = 120


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(base, path, **query):
    url = f"{base}{path}?{urllib.parse.urlencode(query)}"
    with urllib.request.urlopen(url, timeout=10) as response:
        return json.loads(response.read())


def _post(base, path, body):
    request = urllib.request.Request(
        f"{base}{path}", data=json.dumps(body).encode(), headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(request, timeout=10) as response:
        return json.loads(response.read())


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    root = tmp_path_factory.mktemp("server")
    example_dataset(root / "datasets")
    uri = f"sqlite:///{root / 'mlruns' / 'mlflow.db'}"
    raw = example_config(models=("lda",), name="gearml-server-test")
    raw["evaluation"] = {"schemes": ["grouped_cv"], "cv_folds": 3}
    _, result = train(config_from_dict(raw), tracking_uri=uri, datasets_dir=root / "datasets", progress=False)
    port = _free_port()
    log = open(root / "server.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [
            "mlflow",
            "server",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--backend-store-uri",
            uri,
            "--workers",
            "1",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        cwd=root,
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + START_TIMEOUT_S
    try:
        while True:
            try:
                with urllib.request.urlopen(f"{base}/health", timeout=5) as response:
                    if response.status == 200:
                        break
            except (urllib.error.URLError, ConnectionError, OSError) as exc:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(
                        f"mlflow server did not start: {(root / 'server.log').read_text()[-2000:]}"
                    ) from exc
                time.sleep(0.5)
        yield base, result
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # the server and its worker: the process group we started
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


def test_runs_and_metrics_through_rest_api(server):
    base, result = server
    experiment = _get(base, "/api/2.0/mlflow/experiments/get-by-name", experiment_name="gearml-server-test")
    experiment_id = experiment["experiment"]["experiment_id"]
    assert experiment_id == result.experiment_id
    runs = _post(base, "/api/2.0/mlflow/runs/search", {"experiment_ids": [experiment_id]})["runs"]
    assert [r["info"]["run_id"] for r in runs] == [result.runs[0].run_id]
    data = runs[0]["data"]
    metrics = {m["key"]: m["value"] for m in data["metrics"]}
    params = {p["key"]: p["value"] for p in data["params"]}
    assert params["model"] == "lda" and params["dataset"] == "example"
    assert metrics["grouped_cv_accuracy"] == pytest.approx(result.runs[0].metrics["grouped_cv_accuracy"])
    history = _get(
        base,
        "/api/2.0/mlflow/metrics/get-history",
        run_id=result.runs[0].run_id,
        metric_key="grouped_cv_fold_accuracy",
    )["metrics"]
    assert sorted(h["step"] for h in history) == [0, 1, 2]
    assert sum(h["value"] for h in history) / 3 == pytest.approx(metrics["grouped_cv_accuracy"])


def test_champion_alias_through_rest_api(server):
    base, result = server
    version = _get(
        base, "/api/2.0/mlflow/registered-models/alias", name="gearml-server-test", alias="champion"
    )
    assert version["model_version"]["run_id"] == result.champion.run_id
    assert "champion" in version["model_version"]["aliases"]
