"""Regenerate the MLflow UI screenshots in docs/screenshots/ by driving headless Chromium as a user would.

    python -m gearml.train                                            # a store to look at (once)
    python docs/screenshots/take_screenshots.py --tracking-uri sqlite:///mlruns/mlflow.db

Needs Chromium from the system packages and the Playwright Python package, nothing downloaded
(``apt-get install chromium`` and ``pip install playwright``; do not run ``playwright install``). The
script starts ``mlflow ui --backend-store-uri <uri>`` on a free loopback port, walks the README's
steps, writes the PNGs and stops the server. The browser may only reach that server: every other
request is refused and listed at the end.

Steps (one PNG each, 1280x800, palette PNG):

1. ``01_start_page.png``: the start page after choosing **Model training** in the top-left switch
   (MLflow 3.18 opens every experiment in its GenAI view while that switch says GenAI, whatever the
   experiment's ``mlflow.experimentKind`` tag says).
2. ``02_runs_table.png``: the experiment's runs table (not its GenAI overview), **Sort** by the
   leave-one-load-out accuracy, best first (choosing a sort key also shows it as a column; MLflow shows
   no metric column by default), under **Columns** Dataset/Source/Models unticked and the LOLO MAE
   ticked, both metric columns fitted to their numbers (double-click on the header's right edge).
3. ``03_compare_plot.png``: the two best runs ticked, **Compare**; in the parallel-coordinates plot the
   preselected metric (MLflow takes the first one the run logged) replaced by the LOLO MAE and accuracy.
4. ``04_compare_metrics.png``: the same page at its metrics table (not scrolled: in MLflow 3.18 the
   names of that table stay put when its values scroll; the script checks and warns).
5. ``05_run_confusion_matrix.png``: the best run, **Artifacts**, ``figures/confusion_leave_one_load_out.png``.

Exits 1 with the failed step when the UI does not show what the README promises (for example the
experiment opening on the GenAI overview or the metric column missing).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parent
METRIC = "leave_one_load_out_accuracy"
EXTRA_COLUMNS = ("leave_one_load_out_mae_levels",)
HIDDEN_COLUMNS = ("Dataset", "Source", "Models")
ARTIFACT = "figures/confusion_leave_one_load_out.png"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
]
# requests the UI makes that fail on every local server and change nothing a person sees: the signed-in
# user (no auth app), a presigned artifact URL (local artifacts: the UI then downloads them directly)
HARMLESS_HTTP_ERRORS = (
    "/ajax-api/2.0/mlflow/users/current",
    "/ajax-api/2.0/mlflow/artifacts/presigned-download-url",
)


class StepFailed(RuntimeError):
    pass


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def mlflow_ui(tracking_uri: str, port: int, log_path: Path, timeout_s: float = 180.0):
    """``mlflow ui --backend-store-uri <uri>`` on 127.0.0.1:<port>; yields the base URL, then stops it."""
    mlflow_cli = shutil.which("mlflow")
    cmd = [mlflow_cli] if mlflow_cli else [sys.executable, "-m", "mlflow"]
    # the README's command; loopback only, a free port, one worker (a shared 2-core machine)
    cmd += ["ui", "--backend-store-uri", tracking_uri]
    cmd += ["--host", "127.0.0.1", "--port", str(port), "--workers", "1"]
    env = dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true", DO_NOT_TRACK="true")
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            if proc.poll() is not None:
                raise StepFailed(f"mlflow ui exited with {proc.returncode}:\n{log_path.read_text()[-2000:]}")
            try:
                with urllib.request.urlopen(base + "/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                pass
            if time.monotonic() > deadline:
                raise StepFailed(f"mlflow ui did not answer on {base} within {timeout_s:.0f} s")
            time.sleep(1)
        print(f"started: {' '.join(cmd)}  ->  {base}")
        yield base
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)  # the server's own process group (workers, job runner)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def optimise_png(path: Path) -> None:
    """Rewrite a screenshot as a 256-colour palette PNG (flat UI colours: no visible loss, ~3x smaller)."""
    from PIL import Image

    with Image.open(path) as img:
        pal = img.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE)
    pal.save(path, optimize=True)


class Session:
    """One fresh Chromium profile on the MLflow UI; each ``shot`` writes and optimises one PNG."""

    def __init__(self, page, base: str, out: Path):
        self.page, self.base, self.out = page, base, out
        self.blocked: list[str] = []
        self.http_errors: list[str] = []
        self.js_errors: list[str] = []
        self.shots: list[Path] = []
        self.step = ""
        self.warnings: list[str] = []
        host = urllib.parse.urlsplit(base).netloc
        page.context.route("**/*", lambda route: self._route(route, host))
        page.on("pageerror", lambda e: self.js_errors.append(str(e)))
        page.on("response", self._response)

    def _route(self, route, host):
        url = route.request.url
        if urllib.parse.urlsplit(url).netloc == host or url.startswith(("data:", "blob:")):
            route.continue_()
        else:
            self.blocked.append(url)
            route.abort()

    def _response(self, response):
        if response.status >= 400 and not any(h in response.url for h in HARMLESS_HTTP_ERRORS):
            self.http_errors.append(f"{response.status} {response.url}")

    def shot(self, name: str) -> None:
        path = self.out / name
        time.sleep(1.0)  # let charts finish their transitions
        self.page.screenshot(path=str(path))
        optimise_png(path)
        self.shots.append(path)
        print(f"  {path.name}: {path.stat().st_size // 1024} KiB")

    def close_assistant(self) -> None:
        """The MLflow Assistant side panel opens by itself on a first visit; a person closes it."""
        panel_close = self.page.get_by_role("button", name="Close", exact=True)
        with contextlib.suppress(Exception):
            panel_close.first.click(timeout=5000)


def runs_table_column(page, metric: str):
    return page.locator(f".ag-header-cell[col-id='metrics.`{metric}`']")


def tick_column(page, label: str, ticked: bool = True) -> None:
    """Tick (or untick) ``label`` in the runs table's **Columns** tree, if it is not so already."""
    node = page.locator(".du-bois-light-tree-treenode").filter(
        has=page.locator(f".du-bois-light-tree-title:text-is('{label}')")
    )
    node.first.wait_for(timeout=10000)
    if ("checkbox-checked" in (node.first.get_attribute("class") or "")) != ticked:
        node.first.locator(".du-bois-light-tree-title").click()


def take(base: str, experiment: str, out: Path, chromium: str, width: int, height: int) -> Session:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw, tempfile.TemporaryDirectory(prefix="gearml-chromium-") as profile:
        ctx = pw.chromium.launch_persistent_context(
            profile,
            executable_path=chromium,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": width, "height": height},
            device_scale_factor=1,
        )
        ctx.set_default_timeout(30000)
        page = ctx.new_page()
        s = Session(page, base, out)
        try:
            _walk(s, page, base, experiment)
        except Exception as exc:
            failed = Path(tempfile.gettempdir()) / "take_screenshots_failed.png"
            with contextlib.suppress(Exception):
                page.screenshot(path=str(failed))
            raise StepFailed(f"step {s.step}: {exc} (the page then: {failed})") from exc
        finally:
            ctx.close()
    return s


def _walk(s: Session, page, base: str, experiment: str) -> None:
    step = s.step = "1 start page"
    print(f"{step}: {base}/")
    page.goto(base + "/")
    page.get_by_text("Welcome to MLflow").wait_for()
    s.close_assistant()
    page.get_by_text("Model training", exact=True).first.click()
    page.get_by_role("link", name=experiment, exact=True).first.wait_for()
    s.shot("01_start_page.png")

    step = s.step = "2 runs table"
    print(f"{step}: open {experiment!r}")
    page.get_by_role("link", name=experiment, exact=True).first.click()
    page.locator(".ag-row").first.wait_for()
    if "/runs" not in page.url or page.get_by_text("Send your first trace").count():
        raise StepFailed(f"{experiment!r} did not open on its runs table ({page.url})")
    if runs_table_column(page, METRIC).count():
        print(f"  {METRIC} is already a column")
    page.get_by_role("button", name="Sort:").first.click()
    page.locator(f"[data-testid='sort-select-{METRIC}']").first.click()  # closes the menu
    page.get_by_role("button", name="Sort:").first.click()
    page.locator("[data-testid='sort-select-desc']").first.click()  # best first
    page.keyboard.press("Escape")
    page.get_by_role("button", name="Columns").first.click()
    for label in HIDDEN_COLUMNS:  # room for the metrics in 1280 px without scrolling
        tick_column(page, label, ticked=False)
    for label in EXTRA_COLUMNS:
        tick_column(page, label)
    page.keyboard.press("Escape")
    for metric in (METRIC, *EXTRA_COLUMNS):  # double-click on the header's edge: fit the full numbers
        runs_table_column(page, metric).first.locator(".ag-header-cell-resize").dblclick()
    # rows by their row-index (the grid's display order), not by DOM order
    n_rows = page.locator(".ag-row").evaluate_all(
        "rs => new Set(rs.map(r => r.getAttribute('row-index'))).size"
    )

    def cell(i: int, col_id: str):
        return page.locator(f".ag-row[row-index='{i}'] [col-id='{col_id}']").first

    values = [cell(i, f"metrics.`{METRIC}`").inner_text().strip() for i in range(n_rows)]
    if not values or not all(v.replace(".", "", 1).isdigit() for v in values):
        raise StepFailed(f"the {METRIC} column shows {values!r}")
    if [float(v) for v in values] != sorted((float(v) for v in values), reverse=True):
        raise StepFailed(f"the runs are not sorted by {METRIC}, best first: {values!r}")
    page.mouse.move(5, height_of(page) - 5)
    s.shot("02_runs_table.png")
    best = [
        cell(i, "attributes.`Run Name`").locator("a").first.inner_text().strip()
        for i in range(min(2, n_rows))
    ]
    print(f"  {METRIC}: {values}; best two runs {best}")

    step = s.step = "3 compare"
    print(f"{step}: tick {best}, Compare")
    for i in range(2):
        page.locator(f".ag-row[row-index='{i}'] input.ag-checkbox-input").first.check()
    page.get_by_role("button", name="Compare", exact=True).click()
    page.get_by_text("Comparing 2 Runs").wait_for()
    page.locator(".js-plotly-plot").first.wait_for()
    metrics_box = page.get_by_text("Metrics:", exact=True).locator("xpath=following::input[1]")
    selector = metrics_box.locator("xpath=ancestor::*[contains(@class, 'select-selector')][1]")
    removes = selector.locator("[class*='selection-item-remove']")
    while removes.count():  # MLflow preselects the first logged metric; show the two that matter
        removes.first.click()
    for metric in (*EXTRA_COLUMNS, METRIC):  # the last one colours the lines
        metrics_box.click()
        metrics_box.fill(metric)
        page.locator(f"[class*='select-item-option'][title='{metric}']").first.click()
    page.keyboard.press("Escape")
    page.locator(".js-plotly-plot").get_by_text(METRIC, exact=True).first.wait_for()
    page.mouse.move(5, height_of(page) - 5)  # no hover label over the plot
    s.shot("03_compare_plot.png")

    step = s.step = "4 compare metrics table"
    title = page.get_by_text("Metrics", exact=True).last  # the section under Parameters
    title.evaluate("e => e.scrollIntoView({block: 'start'})")
    page.mouse.wheel(0, -120)  # with the end of the parameters above it
    grids = page.locator(".ReactVirtualized__Grid")
    grids.first.wait_for()
    names_values = grids.evaluate_all("gs => gs.map(g => g.innerText.split('\\n').slice(0, 3))")
    print(f"  metrics table, first rows: {names_values}")
    s.shot("04_compare_metrics.png")
    if grids.count() == 2:  # names | values: do they scroll together?
        grids.nth(1).hover()
        page.mouse.wheel(0, 200)
        time.sleep(1)
        tops = grids.evaluate_all("gs => gs.map(g => g.scrollTop)")
        if tops[0] != tops[1]:
            s.warnings.append(
                f"compare page, Metrics table: scrolled, the values moved by {tops[1]} px and the names by "
                f"{tops[0]} px, so names sit beside other metrics' values (MLflow UI defect)"
            )
        page.mouse.wheel(0, -200)

    step = s.step = "5 run artifact"
    print(f"{step}: open run {best[0]!r}, Artifacts, {ARTIFACT}")
    page.go_back()
    page.get_by_role("link", name=best[0], exact=True).first.click()
    page.get_by_role("tab", name="Artifacts").or_(page.get_by_text("Artifacts", exact=True)).first.click()
    folder, filename = ARTIFACT.split("/")
    page.get_by_text(folder, exact=True).first.click()
    page.get_by_text(filename, exact=True).first.click()
    page.get_by_text(ARTIFACT, exact=True).wait_for()  # the preview's title
    page.wait_for_function(
        "() => Array.from(document.images).some(i => i.complete && i.naturalWidth >= 300)"
    )  # the figure itself, decoded (icons are smaller)
    s.shot("05_run_confusion_matrix.png")


def height_of(page) -> int:
    return page.viewport_size["height"] if page.viewport_size else 800


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument(
        "--tracking-uri",
        default=os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///mlruns/mlflow.db"),
        help="the store to show (default: $MLFLOW_TRACKING_URI, else sqlite:///mlruns/mlflow.db)",
    )
    parser.add_argument("--experiment", default="gearml-default", help="experiment (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=HERE, help="folder of the PNGs (default: this script's)")
    parser.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    parser.add_argument("--port", type=int, default=0, help="server port (default: a free one)")
    parser.add_argument("--size", default="1280x800", help="window size WxH (default: %(default)s)")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    if not Path(args.chromium).exists():
        parser.error(f"no Chromium at {args.chromium} (apt-get install chromium)")
    args.out.mkdir(parents=True, exist_ok=True)
    port = args.port or free_port()
    with tempfile.TemporaryDirectory(prefix="gearml-mlflow-ui-") as tmp:
        log = Path(tmp) / "mlflow-ui.log"
        try:
            with mlflow_ui(args.tracking_uri, port, log) as base:
                session = take(base, args.experiment, args.out, args.chromium, width, height)
        except StepFailed as exc:
            print(f"take_screenshots: failed: {exc}", file=sys.stderr)
            return 1
    for label, items in (
        ("requests refused (not the local server)", session.blocked),
        ("HTTP errors", session.http_errors),
        ("JavaScript errors", session.js_errors),
        ("WARNING: what a person would misread", session.warnings),
    ):
        if items:
            print(f"{label}: {len(items)}")
            for item in sorted(set(items))[:20]:
                print(f"  {item}")
    print(f"wrote {len(session.shots)} screenshots to {args.out}")
    return 1 if session.js_errors else 0


if __name__ == "__main__":
    sys.exit(main())
