import json
import re
import shutil
import subprocess

import imageio.v3 as iio
import pytest

from eil.stages.collect import collect, make_config

BROWSER = shutil.which("chromium-headless-shell") or shutil.which("chromium")


def _browse(page, *flags):
    """Chromium (headless) on ``page``: (its stdout, stderr)."""
    r = subprocess.run(
        [
            BROWSER,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--v=0",
            *flags,
            page.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return r.stdout, r.stderr


def test_report_of_a_run(tiny_run, tmp_path, eil_cli):
    r = eil_cli("report", tiny_run)
    assert r.returncode == 0, r.stderr
    page = tiny_run / "report.html"
    text = page.read_text()
    assert text.startswith("<!-- eil report -->")
    assert "<table>" in text and "| EIL |" not in text  # markdown tables became HTML
    assert "<td>EIL</td>" in text and "differs from the paper" in text
    strips = re.findall(r'alt="demo_(\d+) frames"', text)
    assert strips == ["0", "1", "2", "3"]  # the tiny profile's 4 demos
    assert "extraneous kept" in text and "task dropped" in text  # where labels disagree
    assert "data:video/mp4;base64," in text and "Training curves" in text
    assert 'src="RUN' not in text and 'src="/' not in text  # nothing outside the page
    # a page elsewhere: only replaced with --force, and only an earlier page
    other = tmp_path / "page.html"
    other.write_text("mine")
    r = eil_cli("report", tiny_run, "--out", other)
    assert r.returncode == 2 and "already exists" in r.stderr
    r = eil_cli("report", tiny_run, "--out", other, "--force")
    assert r.returncode == 2 and "not an eil report" in r.stderr and other.read_text() == "mine"
    r = eil_cli("report", tmp_path)
    assert r.returncode == 2 and "neither an eil run folder nor" in r.stderr


@pytest.mark.skipif(BROWSER is None, reason="no Chromium (scripts/system-deps.sh installs it)")
def test_report_in_a_real_browser(tiny_run, tmp_path, eil_cli):
    """The page loads in Chromium with no console error, every image decodes, and the
    screenshot is the page (not blank): the table and the strips drawn."""
    page = tmp_path / "report.html"
    assert eil_cli("report", tiny_run, "--out", page).returncode == 0
    dom, log = _browse(page, "--dump-dom")
    images = re.search(r"<title>eil report: (\d+) images, (\d+) broken</title>", dom)
    assert images is not None, dom[:500]
    assert int(images[1]) >= 6 and images[2] == "0", images[0]
    errors = [line for line in log.splitlines() if "CONSOLE" in line or "Uncaught" in line]
    assert not errors, errors
    shot = tmp_path / "shot.png"
    _browse(page, f"--screenshot={shot}", "--window-size=1200,1600")

    pixels = iio.imread(shot)[..., :3].astype(float)
    assert pixels.shape[:2] == (1600, 1200)
    assert pixels.std() > 20 and (pixels.mean(-1) < 128).mean() > 0.01  # text, tables, frames


def test_filter_places_new_demos_against_a_runs_alignment(tiny_run, tmp_path, eil_cli):
    """eil filter: new demos embedded with the run's encoder, joined to its UVA walk,
    written as eil align writes (a page of it too); refused against an alignment of given
    embeddings, which has no encoder for the new demos."""

    new = collect(make_config("reach", episodes=3, image_size=32, seed=77), tmp_path / "n.h5")
    r = eil_cli("filter", "--aligned", tiny_run, "--data", new, "--out", tmp_path / "f")
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "f" / "report.json").read_text())
    assert report["demos"] == 3 and report["joined_to"].endswith("align")
    assert report["options"] == json.loads((tiny_run / "align/report.json").read_text())["options"]
    assert "metrics" in report and (tmp_path / "f" / "alignment.png").is_file()
    r = eil_cli("report", tmp_path / "f")  # an align folder's page
    assert r.returncode == 0, r.stderr
    data, embeddings = tiny_run / "data/extraneous.h5", tiny_run / "embeddings.npz"
    r = eil_cli("align", "--data", data, "--embeddings", embeddings, "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr
    r = eil_cli("filter", "--aligned", tmp_path / "a", "--data", new, "--out", tmp_path / "g")
    assert r.returncode == 2 and "no encoder to embed new demos" in r.stderr, r.stderr
    assert not (tmp_path / "g").exists()
