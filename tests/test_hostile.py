"""A hostile user of the command line: outputs over inputs, read-only and full disks, reruns,
two processes at once, Ctrl-C, absurd numbers. Every case runs the real command line and
asserts the exit status, one line on stderr and no traceback, an unchanged input folder, and a
run folder either complete (run.json) or absent or unchanged (docs/reliability.md)."""

import contextlib
import hashlib
import json
import shutil
import signal
import subprocess
import sys
import time

import pytest
from conftest import REPO, WOLF_SPEC, run_cli
from test_bad_inputs import _one_line

# A full run made quick: a decimated reference, a short fit, no free-form layer.
QUICK = ("--faces", "2000", "--iterations", "2", "--freeform", "0")
AVATAR_FILES = {"aligned.ply", "aligned.json", "avatar_fit.ply", "fit.json", "avatar.ply", "avatar_shape.json"}


def digest(folder) -> dict:
    """sha256 of every file under ``folder`` (hidden ones included), by relative path."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def complete(run) -> dict:
    """Assert ``run`` is a whole run folder (run.json complete, its files exactly those there)."""
    info = json.loads((run / "run.json").read_text())
    assert info["complete"] is True
    assert set(info["files"]) == set(digest(run)) - {"run.json"}
    return info


def no_leftovers(parent):
    """No temporary folder, renamed-aside run, lock or probe file of ours in ``parent``."""
    left = [p.name for p in parent.rglob(".*") if ".tmp" in p.name or p.name.endswith(".lock") or "probe" in p.name]
    assert not left, left


def fails(args, status, *needles):
    """Run the command line; assert the status, one line (holding ``needles``), no traceback."""
    rc, _, err = run_cli(*args)
    if status == 2:
        _one_line(rc, err, needles)
    else:
        lines = err.strip().splitlines()
        assert rc == status and len(lines) == 1 and "Traceback" not in err, (rc, err[-2000:])
        assert all(n in lines[0] for n in needles), lines[0]
    return err.strip()


@pytest.fixture
def ds(tmp_path, wolf):
    """A copy of the wolf dataset and its digest, checked unchanged after the test."""
    d = tmp_path / "ds"
    shutil.copytree(wolf, d)
    before = digest(d)
    yield d
    assert digest(d) == before, "the input folder changed"


@pytest.fixture(scope="module")
def good_run(tmp_path_factory, wolf):
    """A good 64^3 run without the avatar (a copy is what the reruns below write over)."""
    out = tmp_path_factory.mktemp("good") / "run"
    rc, _, err = run_cli("reconstruct", wolf, out, "--resolution", "64", "--no-avatar")
    assert rc == 0, err
    return out


@pytest.fixture(scope="module")
def raced_run(tmp_path_factory, wolf):
    """A full run, while which a second reconstruct into the same folder was tried:
    (the run folder, the second one's (status, stderr), the first one's (status, stderr))."""
    parent = tmp_path_factory.mktemp("raced")
    out = parent / "run"
    cmd = [sys.executable, "-m", "avatar_steps", "reconstruct", str(wolf), str(out), "--resolution", "64", *QUICK]
    first = subprocess.Popen(cmd, cwd=REPO, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not (parent / ".run.lock").exists() and first.poll() is None and time.time() - t0 < 60:
        time.sleep(0.01)
    second = run_cli(*cmd[3:])
    err = first.communicate()[1]
    return out, (second[0], second[2]), (first.returncode, err)


@contextlib.contextmanager
def mounted(path, *commands):
    """Run the mount commands on ``path`` (made first), unmount after; skip where mount fails
    (as root chmod does not stop a write: a real read-only or full file system is needed)."""
    path.mkdir()
    for c in commands:
        p = subprocess.run(c, capture_output=True, text=True)
        if p.returncode:
            subprocess.run(["umount", str(path)], capture_output=True)
            pytest.skip(f"cannot {' '.join(c[:3])} here ({p.stderr.strip() or 'not permitted'}); case not run")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], capture_output=True)


# ---------------------------------------------------------------- outputs over inputs
def test_reconstruct_into_the_dataset_itself(ds):
    fails(["reconstruct", ds, ds, "--resolution", "32"], 2, str(ds), "(output)", "the input itself")


def test_reconstruct_into_the_ground_truth(ds):
    fails(["reconstruct", ds, ds / "gt", "--resolution", "32"], 2, "gt", "(output)", "inside it")


def test_reconstruct_into_a_folder_holding_the_dataset(ds, tmp_path):
    before = digest(tmp_path)
    fails(["reconstruct", ds, tmp_path, "--resolution", "32"], 2, "(output)", "does not hold")
    assert digest(tmp_path) == before


def test_reconstruct_into_an_existing_file(ds, tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    fails(["reconstruct", ds, f, "--resolution", "32"], 2, "notes.txt", "(folder)", "existing file")
    assert f.read_text() == "mine"


def test_reconstruct_over_a_folder_that_is_no_run(ds, tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("years of work")
    fails(["reconstruct", ds, home, "--resolution", "32"], 2, "home", "(folder)", "replace whole")
    assert digest(home) == {"thesis.tex": hashlib.sha256(b"years of work").hexdigest()}


@pytest.mark.parametrize(
    "args",
    [
        ["segment", "{ds}", "{ds}/silhouettes"],
        ["calibrate", "{ds}", "{ds}"],
        ["check", "{ds}", "--out", "{ds}"],  # a folder given as the JSON file: it was replaced
        ["check", "{ds}", "--out", "{ds}/check.json"],
        ["evaluate", "{ds}", "{run}", "--out", "{ds}/gt/metrics.json"],
        ["color", "{ds}", "{ds}"],
        ["avatar-figures", "{ds}", "{run}", "--out", "{ds}/figures"],
        ["reference-figure", "{ds}", "{run}", "--out", "{ds}/images/view_00.png"],
    ],
    ids=["segment", "calibrate", "check folder", "check file", "evaluate", "color", "avatar-figures", "ref-figure"],
)
def test_other_commands_never_write_into_the_dataset(args, ds, good_run):
    run_before = digest(good_run)
    fails([a.format(ds=ds, run=good_run) for a in args], 2, "(output)", str(ds))
    assert digest(good_run) == run_before


def test_render_into_the_folder_of_its_spec(tmp_path):
    specs = tmp_path / "specs"
    specs.mkdir()
    shutil.copy(WOLF_SPEC, specs / "wolf.yaml")
    before = digest(specs)
    fails(["render", specs / "wolf.yaml", specs], 2, "(output)", "does not hold the input file")
    assert digest(specs) == before


def test_hull_into_its_own_silhouettes(good_run, tmp_path):
    seg = tmp_path / "seg"
    shutil.copytree(good_run, seg)
    before = digest(seg)
    fails(["hull", seg, seg / "masks", "--resolution", "32"], 2, "(output)", "inside it")
    assert digest(seg) == before


# ---------------------------------------------------------------- disks that refuse
def test_read_only_output(ds, tmp_path):
    ro = tmp_path / "ro"
    with mounted(ro, ["mount", "--bind", str(ro), str(ro)], ["mount", "-o", "remount,bind,ro", str(ro)]):
        fails(["reconstruct", ds, ro / "run", "--resolution", "32"], 2, "run", "(write)", "Read-only file system")
        assert not (ro / "run").exists()


def test_full_disk(ds, tmp_path):
    with mounted(tmp_path / "small", ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(tmp_path / "small")]) as d:
        (d / "filler").write_bytes(b"\0" * (1024 - 96) * 1024)  # 96 KiB left: the run needs 230
        fails(["reconstruct", ds, d / "run", "--resolution", "64", "--no-avatar"], 2, "(write)", "space")
        assert sorted(p.name for p in d.iterdir()) == ["filler"]  # no run, no temporary folder


# ---------------------------------------------------------------- reruns
def test_failed_rerun_keeps_the_earlier_run(ds, good_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(good_run, run)
    before = digest(run)
    fails(["reconstruct", ds, run, "--views", "2"], 2, "skeleton.views", "nothing written")
    assert digest(run) == before
    complete(run)
    no_leftovers(tmp_path)


def test_rerun_without_avatar_leaves_no_avatar_file(ds, raced_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(raced_run[0], run)
    assert AVATAR_FILES <= set(digest(run))
    rc, _, err = run_cli("reconstruct", ds, run, "--resolution", "64", "--no-avatar")
    assert rc == 0 and "Traceback" not in err, err
    info = complete(run)
    assert not AVATAR_FILES & set(info["files"]) and not (run / "avatar.glb").exists()
    assert info["options"]["avatar"] is False and info["options"]["resolution"] == 64
    assert info["inputs"] == {k: v for k, v in digest(ds).items() if k in info["inputs"]}
    assert {"dataset.yaml", "cameras.json", "images/view_00.png", "backgrounds/view_07.png"} <= set(info["inputs"])
    no_leftovers(tmp_path)


def test_a_killed_runs_leftovers_are_cleared(ds, tmp_path):
    (tmp_path / ".run.tmp-999999").mkdir()  # what a kill -9 during a run leaves
    (tmp_path / ".run.tmp-999999" / "hull.npz").write_bytes(b"half")
    rc, _, err = run_cli("reconstruct", ds, tmp_path / "run", "--resolution", "64", "--no-avatar")
    assert rc == 0, err
    complete(tmp_path / "run")
    no_leftovers(tmp_path)


def test_hull_starts_the_run_folder_again(good_run, raced_run, tmp_path):
    seg, run = tmp_path / "seg", tmp_path / "run"
    shutil.copytree(good_run, seg)
    shutil.copytree(raced_run[0], run)
    (run / "FAILED.json").write_text('{"stage": "skeleton", "error": "old"}')
    (run / "figures").mkdir()
    (run / "figures" / "avatar.png").write_bytes(b"old")
    before = digest(seg)
    rc, _, err = run_cli("guard", "--run", run, "--", "hull", seg, run, "--resolution", "48")
    assert rc == 0 and "Traceback" not in err, err
    assert digest(seg) == before
    left = {p.split("/")[0] for p in digest(run)}
    assert left == {"masks", "cameras.json", "hull.npz", "hull_mesh.ply", "timings.json"}, left


# ---------------------------------------------------------------- two at once, Ctrl-C
def test_two_reconstructs_into_one_folder(raced_run):
    run, (rc2, err2), (rc1, err1) = raced_run
    assert rc1 == 0 and "Traceback" not in err1, err1[-2000:]
    _one_line(rc2, err2, ["run", "(lock)", "another avatar_steps process holds .run.lock"])
    complete(run)
    no_leftovers(run.parent)


def test_ctrl_c_during_reconstruct(ds, good_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(good_run, run)
    before = digest(run)
    cmd = [sys.executable, "-m", "avatar_steps", "reconstruct", str(ds), str(run), "--resolution", "64", *QUICK]
    # A shell without job control starts background jobs with SIGINT ignored, and Python then
    # installs no KeyboardInterrupt handler: give the child SIGINT's default, as a terminal would.
    p = subprocess.Popen(
        cmd,
        cwd=REPO,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    t0 = time.time()
    # Until the run holds its lock (taken before the work: the hull, the skeleton, the fit and the
    # check's criteria remain, seconds of work), then a little more: Ctrl-C lands in the work.
    # (Waiting for the temporary folder raced with the end of the run on a loaded machine.)
    while not (tmp_path / ".run.lock").exists() and p.poll() is None and time.time() - t0 < 60:
        time.sleep(0.01)
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    err = p.communicate()[1]
    assert p.returncode == 130 and err.strip() == "interrupted", err[-2000:]
    assert digest(run) == before
    no_leftovers(tmp_path)


@pytest.mark.parametrize(
    "sig, status, line", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")]
)
def test_a_swallowed_stop_signal_still_stops_the_run(
    good_run, raced_run, tmp_path, monkeypatch, capsys, sig, status, line
):
    """trimesh imports its optional parts inside ``except BaseException``: a Ctrl-C landing there
    is lost. The run must still end interrupted, its folder as it was, nothing written."""
    import os

    from avatar_steps import cli
    from avatar_steps.steps import hull

    seg, run = tmp_path / "seg", tmp_path / "run"
    shutil.copytree(good_run, seg)
    shutil.copytree(raced_run[0], run)
    before = digest(run)
    real = hull.carve

    def swallowing_carve(*a, **k):
        try:  # as trimesh's optional imports do
            os.kill(os.getpid(), sig)
            time.sleep(1)  # the handler runs here, and its exception is dropped below
        except BaseException:
            pass
        return real(*a, **k)

    monkeypatch.setattr(hull, "carve", swallowing_carve)
    assert cli.main(["hull", str(seg), str(run), "--resolution", "48"]) == status
    assert capsys.readouterr().err.strip() == line
    assert digest(run) == before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handlers are put back
    from avatar_steps import io

    io.write_json(tmp_path / "after.json", {"written": True})  # and a write after main() is not stopped
    no_leftovers(tmp_path)


# ---------------------------------------------------------------- numbers
NUMBERS = [
    (["reconstruct", "{ds}", "{out}", "--views", "0"], ["--views", "at least 1", "got 0"]),
    (["reconstruct", "{ds}", "{out}", "--views", "1.5"], ["--views", "an integer"]),
    (["reconstruct", "{ds}", "{out}", "--margin", "100000"], ["--margin", "0 to 200"]),
    (["reconstruct", "{ds}", "{out}", "--margin", "3000"], ["--margin", "0 to 200"]),
    (["reconstruct", "{ds}", "{out}", "--threshold", "nan"], ["--threshold", "finite", "above 0"]),
    (["reconstruct", "{ds}", "{out}", "--iterations", "-1"], ["--iterations", "0 to 200"]),
    (["reconstruct", "{ds}", "{out}", "--freeform", "1e9"], ["--freeform", "an integer"]),
    (["reconstruct", "{ds}", "{out}", "--refine", "51"], ["--refine", "0 to 50"]),
    (["reconstruct", "{ds}", "{out}", "--smooth", "-3"], ["--smooth", "0 to 1000"]),
    (["reconstruct", "{ds}", "{out}", "--faces", "10"], ["--faces", "500 to 1000000"]),
    (["check", "{ds}", "--margin", "3000"], ["--margin", "0 to 200"]),
    (["animate", "a.glb", "{out}.png", "--arms", "inf"], ["--arms", "-180 to 180"]),
    (["render", str(WOLF_SPEC), "{out}", "--member", "-1"], ["--member", "at least 0"]),
    (["reconstruct", "{ds}"], ["(arguments)", "required: out"]),
    (["reconstruct", "{ds}", "{out}", "--colour", "red"], ["(arguments)", "unrecognized", "--colour"]),
]


@pytest.mark.parametrize("args,needles", NUMBERS, ids=[f"{a[0]} {' '.join(a[-2:])}" for a, _ in NUMBERS])
def test_numbers_out_of_range(args, needles, ds, tmp_path):
    out = tmp_path / "out"
    line = fails([a.format(ds=ds, out=out) for a in args], 2, "(command line)", *needles)
    assert line.startswith("error: (command line): ")
    assert not out.exists()


def test_help_is_argparse_own():
    rc, out, err = run_cli("reconstruct", "--help")
    assert rc == 0 and "usage:" in out and "--margin" in out and not err


def test_version_names_the_package_and_its_version():
    from avatar_steps import __version__

    rc, out, err = run_cli("--version")
    assert rc == 0 and out.strip() == f"avatar_steps {__version__}" and not err, (rc, out, err)


# ---------------------------------------------------------------- files, bugs and memory
@pytest.mark.parametrize("content", ["[1, 2]", '{"timings_s": 5}'], ids=["a list", "timings a number"])
def test_aggregate_of_a_metrics_file_that_is_not_an_object(content, tmp_path):
    m = tmp_path / "wolf" / "v4_r64" / "metrics.json"
    m.parent.mkdir(parents=True)
    m.write_text(content)
    fails(["aggregate", tmp_path / "table", m], 2, "metrics.json")
    assert not (tmp_path / "table").exists()


def _patched(raise_what, *args):
    """The command line, with ``slices`` made to raise ``raise_what`` (a stand-in for a bug)."""
    code = (
        "import sys, avatar_steps.steps.pose as p\n"
        f"def boom(args): raise {raise_what}\n"
        "p.cmd_slices = boom\n"
        "from avatar_steps.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    p = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, cwd=REPO)
    return p.returncode, p.stderr


def test_a_bug_is_one_line_and_its_traceback_is_asked_for(tmp_path):
    rc, err = _patched("KeyError('occupancy')", "slices", tmp_path)
    assert rc == 70 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("error: internal error (a bug): KeyError: 'occupancy'; rerun with --debug"), err
    rc, err = _patched("KeyError('occupancy')", "--debug", "slices", tmp_path)
    assert rc == 70 and "Traceback" in err and err.strip().splitlines()[-1].startswith("error: internal error")


def test_out_of_memory_is_one_line(tmp_path):
    rc, err = _patched("MemoryError()", "slices", tmp_path)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("error: (memory): (run): more free memory")
