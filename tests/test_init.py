"""`cosim init`: a working folder from a shipped template that runs at once, from the clone.

(.ci/check_wheel.py does the same from an installed wheel on a machine without a compiler.)
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT
from cosim.run import run_scenario
from cosim.shipped import TEMPLATES, InitError, find_scenario, init_folder, shipped_scenarios

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run


@pytest.mark.parametrize("template", TEMPLATES)
def test_a_template_folder_runs_and_gives_the_clones_numbers(tmp_path, template):
    written = init_folder(tmp_path / "work", template)
    assert (tmp_path / "work" / "README.md") in written
    readme = (tmp_path / "work" / "README.md").read_text()
    for name in TEMPLATES[template].scenarios:
        assert f"cosim run {name}" in readme
        ours = run_scenario(tmp_path / "work" / name, out=tmp_path / "ours", figures=False, force=True)
        clone = run_scenario(ROOT / "scenarios" / name, out=tmp_path / "clone", figures=False, force=True)
        assert ours.complete and clone.complete
        for result in ("metrics.json", "timeseries.csv"):
            assert (tmp_path / "ours" / result).read_bytes() == (tmp_path / "clone" / result).read_bytes(), name


def test_init_never_replaces_a_file(tmp_path):
    folder = tmp_path / "work"
    folder.mkdir()
    (folder / "identify.yaml").write_text("mine\n")
    with pytest.raises(InitError, match=r"would replace .*identify\.yaml"):
        init_folder(folder, "identify")
    assert (folder / "identify.yaml").read_text() == "mine\n"
    assert not (folder / "fmus").exists()  # nothing written when anything would be replaced
    with pytest.raises(InitError, match=r"--template: expected one of identify, identify_recording"):
        init_folder(tmp_path / "other", "identfy")


def test_the_command_line_writes_a_folder_and_finds_templates_by_name(tmp_path):
    def cosim(*args):
        return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)], capture_output=True, text=True,
                              cwd=tmp_path)

    made = cosim("init", "mine", "--template", "identify_recording")
    assert made.returncode == 0, made.stderr
    assert "cosim run mine/identify_recording.yaml" in made.stdout
    again = cosim("init", "mine", "--template", "identify_recording")
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "would replace" in again.stderr
    by_name = cosim("run", "test4", "--out", "t4", "--no-figures")
    assert by_name.returncode == 0, by_name.stderr
    assert (tmp_path / "t4" / "metrics.json").is_file()
    assert find_scenario("test4") == ROOT / "scenarios" / "test4.yaml"
    assert find_scenario("paper/test1_slow") == ROOT / "scenarios" / "paper" / "test1_slow.yaml"
    assert "identify_recording" in shipped_scenarios()
    unknown = cosim("run", "tset4")
    assert unknown.returncode == 2 and "tset4" in unknown.stderr


@pytest.mark.parametrize("folder, expected", [("", r"folder '': expected the name of the folder to write"),
                                              ("afile.txt", r"afile\.txt: expected a folder .* it is a file")])
def test_init_into_no_folder_or_a_file_is_one_line_and_writes_nothing(tmp_path, folder, expected):
    (tmp_path / "afile.txt").write_text("mine\n")
    completed = subprocess.run([sys.executable, "-m", "cosim.cli", "init", folder], capture_output=True, text=True,
                               cwd=tmp_path)
    assert completed.returncode == 2 and completed.stderr.count("\n") == 1, completed.stderr
    assert re.search(expected, completed.stderr), completed.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt"]
    assert (tmp_path / "afile.txt").read_text() == "mine\n"


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="mounting a read-only file system needs root (CI runs as root)")
def test_init_on_a_read_only_file_system_is_one_line(tmp_path):
    disk = tmp_path / "ro"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1M", "tmpfs", str(disk)], capture_output=True)
    assert mounted.returncode == 0, mounted.stderr
    try:
        completed = subprocess.run([sys.executable, "-m", "cosim.cli", "init", str(disk / "work")],
                                   capture_output=True, text=True)
    finally:
        subprocess.run(["umount", str(disk)], check=True)
    assert completed.returncode == 2 and completed.stderr.count("\n") == 1, completed.stderr
    assert "cannot be written (Read-only file system)" in completed.stderr


def test_a_missing_extra_is_installed_the_way_this_copy_was():
    """From the clone the editable install's extra (the wheel's own is checked by .ci/check_wheel.py)."""
    from cosim.shipped import install_extra

    assert install_extra("export") == 'pip install -e ".[export]"'
