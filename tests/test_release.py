"""The release check: build the wheel, install it into a fresh virtualenv, run the product from outside the tree.

What a user of ``pip install groupmood-*.whl`` gets: ``groupmood --version``, ``groupmood analyze`` on the
shipped demo clip, ``groupmood serve`` (health, the dashboard page with its CSS/JS, the migrations applied).
Nothing of the source tree may be imported: the commands run in another folder, without ``PYTHONPATH``.
It needs the package index pip is set up with (torch and the rest come from pip's cache when they are there).
"""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
import urllib.request
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from alembic.script import ScriptDirectory

from app import __version__
from app.db.migrate import alembic_config
from tests.conftest import ROOT
from tests.web.conftest import free_port

pytestmark = pytest.mark.slow


@dataclass(frozen=True)
class Release:
    wheel: Path
    venv: Path
    workdir: Path  # outside the source tree
    env: dict[str, str]

    def bin(self, name: str) -> str:
        return str(self.venv / "bin" / name)

    def run(self, *args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            list(args), cwd=self.workdir, env=self.env, capture_output=True, text=True, timeout=timeout, check=False
        )


def clean_env() -> dict[str, str]:
    """This environment without what would point the installed package back at the source tree or settings."""
    drop = ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME", "PYTHONSTARTUP")
    return {k: v for k, v in os.environ.items() if k not in drop and not k.startswith("GROUPMOOD_")}


def must(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 0, f"{proc.args} exited {proc.returncode}:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def release(tmp_path_factory: pytest.TempPathFactory) -> Release:
    tmp = tmp_path_factory.mktemp("release")
    env = clean_env()
    build = [sys.executable, "-m", "build", "--wheel", "--outdir", str(tmp / "dist"), str(ROOT)]
    must(subprocess.run(build, cwd=tmp, env=env, capture_output=True, text=True, timeout=300, check=False))
    (wheel,) = (tmp / "dist").glob("groupmood-*.whl")
    venv = tmp / "venv"
    must(
        subprocess.run([sys.executable, "-m", "venv", str(venv)], env=env, capture_output=True, text=True, check=False)
    )
    workdir = tmp / "elsewhere"
    workdir.mkdir()
    r = Release(wheel, venv, workdir, env)
    # --no-compile: byte-compiling torch's sources would be most of the time; Python compiles on first import
    must(r.run(r.bin("python"), "-m", "pip", "install", "-q", "--no-compile", str(wheel), timeout=900))
    return r


def test_the_wheel_holds_what_the_product_needs_at_run_time(release: Release) -> None:
    names = set(zipfile.ZipFile(release.wheel).namelist())
    for name in (
        "app/_data/templates/base.html",
        "app/_data/static/css/app.css",
        "app/_data/migrations/env.py",
        "app/_data/alembic.ini",
        "app/assets/models/yunet_s.onnx",
        "app/assets/models/minixception_ft.pt",
        "app/assets/models/faceapi_ft.pt",
        "app/assets/models/facerec_ft.pt",
        "app/assets/models/face_expression_model.bin",
        "app/assets/models/reliability-default.json",
        "app/assets/models/anchors-faceapi-ft_minixception-ft.npz",
        "app/assets/models/anchors-faceapi-ft_minixception-ft_facerec-ft.npz",
        "app/assets/models/face_recognition_int8.1.npz",
        "app/assets/models/face_recognition_int8.3.npz",
        "app/assets/demo/walkthrough.mp4",
    ):
        assert name in names, f"{name} is not in {release.wheel.name}"
    versions = {Path(n).name for n in names if n.startswith("app/_data/migrations/versions/")}
    assert versions == {p.name for p in (ROOT / "migrations" / "versions").glob("*.py")}
    licences = {Path(n).name for n in names if "/licenses/" in n}
    assert licences == {
        "LICENSE",
        "LICENSE.walkthrough",
        "LICENSE.yunet",
        "LICENSE.fer-minixception",
        "LICENSE.minixception-ft",
        "LICENSE.face-api",
        "LICENSE.faceapi-ft",
        "LICENSE.anchors-faceapi-ft_minixception-ft",
        "LICENSE.anchors-faceapi-ft_minixception-ft_facerec-ft",
        "LICENSE.face-recognition",
        "LICENSE.facerec-ft",
    }
    assert not any("__pycache__" in n or n.startswith(("tests/", "benchmarks/")) for n in names)


def test_the_installed_package_is_the_one_that_runs(release: Release) -> None:
    where = must(release.run(release.bin("python"), "-c", "import app, app.resources as r; print(app.__file__)"))
    assert Path(where.strip()).is_relative_to(release.venv), where
    assert must(release.run(release.bin("groupmood"), "--version")).strip() == f"groupmood {__version__}"


def test_analyze_the_demo_clip(release: Release) -> None:
    demo = must(
        release.run(release.bin("python"), "-c", "from app.pipeline.assets import DEMO_VIDEO; print(DEMO_VIDEO)")
    )
    demo_path = Path(demo.strip())
    assert demo_path.is_relative_to(release.venv) and demo_path.is_file()
    out = must(release.run(release.bin("groupmood"), "analyze", str(demo_path)))
    # the walkthrough demo: 144 frames, the robot walking up to three groups
    assert "144 frames" in out and re.search(r"^\s+3\s+\d+-144\s", out, re.MULTILINE), out
    assert "video emotion:" in out


def get(url: str) -> tuple[int, bytes]:
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.status, r.read()


@pytest.fixture
def served(release: Release, tmp_path: Path) -> Iterator[tuple[str, Path, subprocess.Popen[bytes], Path]]:
    port, data = free_port(), tmp_path / "data"
    log = tmp_path / "serve.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [release.bin("groupmood"), "serve", "--data", str(data), "--port", str(port), "--demo"],
            cwd=release.workdir,
            env=release.env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while True:
        try:
            if json.loads(get(f"{url}/api/v1/health")[1]).get("worker"):
                break
        except OSError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"groupmood serve did not start:\n{log.read_text()}")
        time.sleep(0.3)
    yield url, data, proc, log
    if proc.poll() is None:
        proc.kill()
        proc.wait(10)


def test_serve_health_dashboard_and_migrations(served: tuple[str, Path, subprocess.Popen[bytes], Path]) -> None:
    url, data, proc, log = served
    status, body = get(f"{url}/api/v1/health")
    assert status == 200 and json.loads(body)["status"] == "ok"
    status, page = get(f"{url}/")
    html = page.decode()
    assert status == 200 and "<html" in html and "groupmood" in html
    linked = re.findall(r'(?:href|src)="(/(?:static|vendor)/[^"]+)"', html)
    assert any(u.endswith(".css") for u in linked) and any(u.endswith(".js") for u in linked), linked
    for path in linked:
        assert get(url + path)[0] == 200, path
    assert json.loads(get(f"{url}/api/v1/recordings")[1])["count"] == 1  # --demo: the shipped clip, queued

    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    with sqlite3.connect(data / "groupmood.db") as db:
        assert db.execute("SELECT version_num FROM alembic_version").fetchall() == [(head,)]

    proc.send_signal(signal.SIGTERM)
    assert proc.wait(60) == 0, log.read_text()
    text = log.read_text()  # the web server shut down, and it stopped its worker before exiting
    assert "Application shutdown complete" in text and re.search(r"worker \S+ stopped", text), text
