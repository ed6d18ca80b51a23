"""Results directories as untrusted ground (redopt.files; docs/reliability.md, Untrusted ground):
links planted in a results directory are never written or read through, names and provenance read
back from its files are checked as a suite's are, and files that are not regular are refused. Each
hostile case gets one line and exit status 2, and nothing outside the directory changes."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest

from redopt.bench import load, load_run, run_suite, write_report
from redopt.bench.results import RESULTS_FILE
from redopt.cli import main
from redopt.errors import ConfigError
from redopt.files import UnsafePathError, atomic_path, inside, make_dirs, open_append, open_read, remove

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "benchmarks" / "smoke.toml"


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """A results directory of the smoke suite (run once; each test works on a copy)."""
    out = tmp_path_factory.mktemp("made") / "results"
    run_suite(SMOKE, out, executor="inline", progress=False)
    return out


@pytest.fixture
def results(made, tmp_path) -> Path:
    copy = tmp_path / "results"
    shutil.copytree(made, copy, symlinks=True)
    return copy


@pytest.fixture
def victim(tmp_path) -> Path:
    """A file outside the results directory that no command may change."""
    f = tmp_path / "outside" / "victim.txt"
    f.parent.mkdir()
    f.write_text("precious\n")
    return f


def _refused(argv: list[str], capsys, *fragments: str) -> str:
    """Run the command; it must exit 2 with one line on stderr holding every fragment."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("redopt: error:"), err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# -- the mechanism -----------------------------------------------------------------------------


def test_inside_refuses_paths_that_leave_the_root_or_pass_through_a_link(tmp_path, victim):
    root = tmp_path / "root"
    (root / "sub").mkdir(parents=True)
    assert inside("sub/x.txt", root) == root / "sub" / "x.txt"
    assert inside(root / "sub" / "y", root) == root / "sub" / "y"  # absolute, but inside
    assert inside("sub/../z", root) == root / "z"
    for bad in ("../outside/victim.txt", "sub/../../x", str(victim), "/etc/passwd"):
        with pytest.raises(UnsafePathError, match="outside"):
            inside(bad, root)
    (root / "link").symlink_to(victim.parent)
    (root / "last").symlink_to(victim)
    (root / "dangling").symlink_to(tmp_path / "nowhere")
    for bad in ("link/victim.txt", "link/new.txt", "last", "dangling"):
        with pytest.raises(UnsafePathError, match="symbolic link"):
            inside(bad, root)
    linked_root = tmp_path / "linked_root"
    linked_root.symlink_to(root, target_is_directory=True)
    assert inside("sub/x.txt", linked_root) == linked_root / "sub" / "x.txt"  # the root itself may be a link


def test_every_writer_and_reader_of_the_mechanism_refuses_links(tmp_path, victim):
    root = tmp_path / "root"
    root.mkdir()
    (root / "last").symlink_to(victim)
    (root / "dir").symlink_to(victim.parent)
    with pytest.raises(UnsafePathError), atomic_path("last", root) as tmp:
        tmp.write_text("x")
    with pytest.raises(UnsafePathError):
        open_append("last", root)
    with pytest.raises(UnsafePathError):
        make_dirs("dir/new", root)
    with pytest.raises(UnsafePathError):
        remove("dir/victim.txt", root)
    with pytest.raises(UnsafePathError):
        open_read("last", root, 1 << 20)
    with pytest.raises(UnsafePathError):
        remove("last", root)  # not even the link: redopt deletes only what it wrote
    assert victim.read_text() == "precious\n" and not (victim.parent / "new").exists()
    os.mkfifo(root / "fifo")
    with pytest.raises(UnsafePathError, match="not a regular file"):
        open_read("fifo", root, 1 << 20)
    with pytest.raises(UnsafePathError, match="not a regular file"):
        open_append("fifo", root)  # opened without blocking, then refused
    (root / "big").write_bytes(b"x" * 100)
    with pytest.raises(UnsafePathError, match="more than"):
        open_read("big", root, 99)


# -- family 1: writes into a results directory follow no link ----------------------------------


@pytest.mark.parametrize("planted", ["report.md", "figures"])
def test_report_writes_through_no_link(results, victim, capsys, planted):
    target = victim if planted == "report.md" else victim.parent
    if planted == "figures":
        shutil.rmtree(results / "figures", ignore_errors=True)
    else:
        (results / planted).unlink(missing_ok=True)
    (results / planted).symlink_to(target)
    before = _tree(victim.parent)
    _refused(["report", str(results)], capsys, planted, "symbolic link")
    assert _tree(victim.parent) == before


@pytest.mark.parametrize("planted", ["results.jsonl", "provenance.json", "suite.toml", ".lock", "runs"])
def test_bench_resume_and_force_write_through_no_link(results, victim, tmp_path, capsys, planted):
    entry = results / planted
    if entry.is_dir():
        shutil.rmtree(entry)
    else:
        entry.unlink(missing_ok=True)
    entry.symlink_to(victim.parent / "made-by-link" if planted == ".lock" else victim)  # .lock: a dangling link
    before = _tree(victim.parent)
    line = _refused(["bench", str(SMOKE), "--out", str(results), "--resume", "--executor", "inline"], capsys)
    assert planted in line
    assert _tree(victim.parent) == before and not (victim.parent / "made-by-link").exists()
    if planted != ".lock":  # --force deletes only what redopt wrote, and a link it did not
        _refused(["bench", str(SMOKE), "--out", str(results), "--force", "--executor", "inline"], capsys, planted)
        assert _tree(victim.parent) == before


def test_a_parts_folder_linked_to_another_directory_neither_reads_nor_deletes_its_rows(made, tmp_path, capsys):
    other = tmp_path / "other"
    run_suite(SMOKE, other, executor="inline", progress=False, only="*/pinv/*")
    parts = other / "results.parts"
    parts.mkdir()
    (parts / "part-000000.parquet").write_bytes((other / RESULTS_FILE).read_bytes())
    before = _tree(parts)
    mine = tmp_path / "mine"
    shutil.copytree(made, mine)
    (mine / "results.parts").symlink_to(parts)
    _refused(["bench", str(SMOKE), "--out", str(mine), "--resume", "--executor", "inline"], capsys, "results.parts")
    _refused(["report", str(mine)], capsys, "results.parts")
    assert _tree(parts) == before


def test_a_run_folder_that_is_a_link_is_refused(results, tmp_path, capsys):
    runs = sorted((results / "runs").iterdir())
    elsewhere = tmp_path / "elsewhere"
    shutil.move(str(runs[0]), elsewhere)
    runs[0].symlink_to(elsewhere)
    case_id = runs[0].name.rsplit("-", 1)[-1]
    with pytest.raises(UnsafePathError, match="symbolic link"):
        load_run(results, case_id)
    _refused(["report", str(results)], capsys, "symbolic link")


def test_run_out_writes_through_no_link(tmp_path, victim, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.json").symlink_to(victim)
    code = main(["run", str(ROOT / "benchmarks" / "smoke_scene.toml"), "--resolver", "pinv", "--out", str(out)])
    capsys.readouterr()
    assert code == 2 and victim.read_text() == "precious\n"


# -- family 2: names and text read back from a results directory --------------------------------


@pytest.mark.parametrize(
    ("column", "value"),
    [("scenario", "/../../../outside/EVIL"), ("resolver", "../x"), ("case_id", "../../runs/x"), ("label", "a\nb")],
)
def test_names_read_back_from_a_table_pass_a_suites_checks(results, tmp_path, capsys, column, value):
    table = pd.read_parquet(results / RESULTS_FILE)
    table[column] = table[column].astype(object)
    table.loc[0, column] = value
    table.to_parquet(results / RESULTS_FILE, index=False)
    (results / "results.csv").unlink()
    shutil.rmtree(results / "figures", ignore_errors=True)
    (results / "report.md").unlink(missing_ok=True)
    line = _refused(["report", str(results)], capsys, column, "row 0")
    assert "\n" not in line
    assert not (tmp_path / "outside").exists() and not (results / "report.md").exists()
    assert not (results / "figures").exists()


def test_a_case_id_that_is_a_path_loads_nothing(results):
    for bad in ("../../etc", "/etc/passwd", "0123456789abcdef/../x"):
        with pytest.raises(ConfigError, match="16 hexadecimal digits"):
            load_run(results, bad)


def test_provenance_text_cannot_start_a_line_of_the_report(results):
    segments = json.loads((results / "provenance.json").read_text())
    segments[0]["suite_name"] = "smoke\necho INJECTED"
    segments[-1]["cpu"] = "cpu\n\nrm -rf ~ #"
    segments[-1]["versions"] = {"numpy\nrm": "2\r\nx"}
    (results / "provenance.json").write_text(json.dumps(segments))
    text = write_report(results).read_text()
    assert not any(line.startswith(("echo", "rm ", "x")) for line in text.splitlines())
    assert "INJECTED" not in text.splitlines()[0]  # an invalid suite name is not the title
    assert "\r" not in text


@pytest.mark.parametrize("name", ["results.jsonl", "provenance.json", "runs/RUN/run.json"])
def test_a_fifo_in_a_results_directory_is_refused_not_waited_on(results, capsys, name):
    if name.startswith("runs/"):
        run = sorted((results / "runs").iterdir())[0]
        name = f"runs/{run.name}/run.json"
    (results / name).unlink(missing_ok=True)
    os.mkfifo(results / name)
    _refused(["report", str(results)], capsys, "not a regular file")


def test_a_clean_directory_still_reports(results):
    assert load(results).shape[0] == 6
    assert write_report(results).is_file()


# -- the second hostile pass's families ----------------------------------------------------------


def test_relative_roots_work_as_the_readme_uses_them(made, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    shutil.copytree(made, tmp_path / "rel")
    assert main(["report", "rel"]) == 0
    assert "report: rel/report.md" in capsys.readouterr().out
    assert main(["run", str(ROOT / "benchmarks" / "smoke_scene.toml"), "--resolver", "pinv", "--out", "r1", "-q"]) == 0
    assert {p.name for p in (tmp_path / "r1").iterdir()} == {"run.json", "run.npz", "metrics.json", "run.png"}
    assert load(Path("rel")).shape[0] == 6


def test_a_link_met_late_is_refused_before_anything_is_written(results, victim, tmp_path, capsys):
    write_report(results)
    figures = results / "figures"
    names = sorted(p.name for p in figures.iterdir())
    (figures / names[-1]).unlink()
    (figures / names[-1]).symlink_to(victim)
    before = {p.name: p.stat().st_mtime_ns for p in figures.iterdir() if not p.is_symlink()}
    _refused(["report", str(results)], capsys, "symbolic link")
    assert {p.name: p.stat().st_mtime_ns for p in figures.iterdir() if not p.is_symlink()} == before
    # a run's file a link: refused by bench --resume before provenance or suite.toml change
    other = tmp_path / "other"
    shutil.copytree(results, other, symlinks=True)
    shutil.rmtree(other / "figures")
    run = sorted((other / "runs").iterdir())[0]
    (run / "run.json").unlink()
    (run / "run.json").symlink_to(victim)
    provenance = (other / "provenance.json").read_bytes()
    _refused(["bench", str(SMOKE), "--out", str(other), "--resume", "--executor", "inline"], capsys, "run.json")
    assert (other / "provenance.json").read_bytes() == provenance and victim.read_text() == "precious\n"
    # run --out --force with a link among what it keeps: nothing written
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.png").symlink_to(victim)
    scene = str(ROOT / "benchmarks" / "smoke_scene.toml")
    code = main(["run", scene, "--resolver", "pinv", "--out", str(out), "--force"])
    capsys.readouterr()
    assert code == 2 and sorted(p.name for p in out.iterdir()) == ["run.png"]


@pytest.mark.parametrize(
    ("column", "value"),
    [
        ("perturb", "{}\n\n# INJECTED"),
        ("timing", "inline\n\n# INJECTED"),
        ("effective_params", '{"joints": "all\\n\\n# INJECTED"}'),
        ("label", "pinv\u2028# INJECTED"),
        ("label", "pinv\x85# INJECTED"),
    ],
)
def test_no_text_column_can_start_a_line(results, capsys, column, value):
    table = pd.read_parquet(results / RESULTS_FILE)
    table[column] = table[column].astype(object)
    table.loc[0, column] = value
    table.to_parquet(results / RESULTS_FILE, index=False)
    _refused(["report", str(results)], capsys, column)


def test_a_journal_row_that_fails_the_checks_is_refused_before_any_compaction(results, capsys):
    journal = results / "results.jsonl"
    row = pd.read_parquet(results / RESULTS_FILE).iloc[0].to_dict()
    row.update(scenario="../../x", case_id="00000000000000aa", case_key="00000000000000bb")
    journal.write_text(json.dumps(row, default=str) + "\n")
    table = (results / RESULTS_FILE).read_bytes()
    _refused(["bench", str(SMOKE), "--out", str(results), "--resume", "--executor", "inline"], capsys, "scenario")
    assert (results / RESULTS_FILE).read_bytes() == table and journal.exists()


def test_a_refusal_naming_a_file_with_a_line_break_is_one_line(results, capsys):
    (results / "x\nredopt: error: forged").write_text("")
    _refused(["bench", str(SMOKE), "--out", str(results), "--force", "--executor", "inline"], capsys, "forged")


def test_no_write_lands_in_a_file_with_another_hard_link(results, victim, capsys):
    (results / ".lock").unlink(missing_ok=True)
    os.link(victim, results / ".lock")
    _refused(["bench", str(SMOKE), "--out", str(results), "--resume", "--executor", "inline"], capsys, "hard links")
    assert victim.read_text() == "precious\n"


def test_an_atomic_write_stays_in_the_folder_it_opened(tmp_path, victim):
    root = tmp_path / "root"
    (root / "figures").mkdir(parents=True)
    with atomic_path("figures/x.png", root) as tmp:
        (root / "figures").rename(root / "moved")  # swapped for a link while the file is written
        (root / "figures").symlink_to(victim.parent)
        tmp.write_bytes(b"png")
    assert (root / "moved" / "x.png").read_bytes() == b"png"
    assert sorted(p.name for p in victim.parent.iterdir()) == ["victim.txt"]


def test_logs_that_ask_too_much_or_nest_too_deep_are_one_line(results, capsys):
    import numpy as np

    run = sorted((results / "runs").iterdir())[0]
    case_id = run.name.rsplit("-", 1)[-1]
    original = (run / "run.npz").read_bytes()
    with np.load(run / "run.npz") as z:
        arrays = {k: z[k] for k in z.files}
    huge = np.lib.format.header_data_from_array_1_0(np.zeros(3))
    huge["shape"] = (10**11,)
    import io
    import zipfile

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        for k, a in arrays.items():
            with zf.open(f"{k}.npy", "w") as f:
                if k == "amsip":
                    np.lib.format.write_array_header_1_0(f, huge)
                else:
                    np.lib.format.write_array(f, a)
    (run / "run.npz").write_bytes(buffer.getvalue())
    with pytest.raises(ConfigError, match="would take"):
        load_run(results, case_id)
    (results / "provenance.json").write_text("[" * 100_000 + "]" * 100_000)
    assert main(["report", str(results)]) in (0, 2)  # a provenance nested too deep reads as none
    capsys.readouterr()
    (run / "run.npz").write_bytes(original)
    (run / "run.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_run(results, case_id)


def test_a_root_named_like_one_of_its_folders_is_read_as_itself(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["bench", str(SMOKE), "--out", "runs", "--executor", "inline", "--only", "*/pinv/0", "-q"]) == 0
    capsys.readouterr()
    folders = list((tmp_path / "runs" / "runs").iterdir())
    assert len(folders) == 1 and (folders[0] / "run.json").is_file()  # runs/runs/NAME, not runs/NAME
    assert "figures/timeseries_smoke.png" in (tmp_path / "runs" / "report.md").read_text()
    assert (tmp_path / "runs" / "figures" / "timeseries_smoke.png").is_file()


def test_a_temporary_name_swapped_for_a_link_is_not_followed(tmp_path, victim):
    root = tmp_path / "root"
    root.mkdir()
    with pytest.raises(UnsafePathError, match="replaced"), atomic_path("x.png", root) as tmp:
        (name,) = [p.name for p in root.iterdir()]
        (root / name).unlink()
        (root / name).symlink_to(victim)  # swapped while it is written
        tmp.write_bytes(b"png")
    assert victim.read_text() == "precious\n" and not (root / "x.png").exists()
