"""Shared fixtures, and the test processes' settings of PyTensor and BLAS."""
import os

import numpy  # noqa: F401  (loads NumPy's OpenBLAS, so that the thread limit below reaches it)
import pytest
import scipy.linalg  # noqa: F401  (loads SciPy's own OpenBLAS, likewise)

# PyTensor stores, on every graph node it creates, the source lines of the code that created it
# (shown only in its error messages). Reading those lines is a quarter of the time the
# calibration models take to build and compile; with a limit of 0 nothing is recorded. Set
# before PyTensor is imported (here and in the worker processes the tests start); a value
# given in PYTENSOR_FLAGS comes later and wins.
os.environ["PYTENSOR_FLAGS"] = ",".join(f for f in ("traceback__limit=0", os.environ.get("PYTENSOR_FLAGS")) if f)


def _one_blas_thread() -> None:
    """One BLAS/OpenMP thread in this test process (a runtime limit, no environment variable).

    The suite runs one pytest worker per core; OpenBLAS's default of one thread per core in
    each of them oversubscribes the cores, and its spinning threads then make the batched
    eigenvalue problems several times slower. Processes the tests start (executor workers,
    the command line) begin with the library defaults: the limit is not inherited, so the
    executors' own one-thread limit is still what the executor tests see.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(limits=1)


_one_blas_thread()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Extends the limit to BLAS/OpenMP libraries loaded since."""
    _one_blas_thread()


CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


@pytest.fixture(scope="session")
def chromium_driver(tmp_path_factory):
    """Headless Debian Chromium under Selenium 4, with the browser console log enabled.

    Skips with the reason when selenium, chromium or chromedriver is missing (.ci/run installs
    Debian's ``chromium`` and ``chromium-driver``). Read ``driver.get_log("browser")`` once
    before loading a page to drop the entries of earlier tests.
    """
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    from selenium.webdriver.chrome.service import Service

    for path in (CHROMIUM, CHROMEDRIVER):
        if not os.access(path, os.X_OK):
            pytest.skip(f"{path} not found: apt-get install chromium chromium-driver")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}",
    ):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()
