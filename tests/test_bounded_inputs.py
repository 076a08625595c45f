"""Memory and time bounded by what is read: a log at each documented limit (``identify/log.py``: ``MAX_ROWS``
as read and on the control-period grid, within ``MEMORY_BUDGET_BYTES``) is read in a subprocess whose address
space is limited to what the interpreter and the package take at import plus that budget
(``resource.setrlimit(RLIMIT_AS)``); a log beyond a limit is refused in one line naming the field and the
limit, exit 2, before its data is read; a resampling that changes the row count a lot is said on stderr.
``tecvp report`` streams a sweep's results.csv (the columns it needs, row by row, summed per gain set) and
refuses more gain sets than its budget holds (``tuning/html_reports.py``).

The big inputs are cheap to make: an NPZ is written entry by entry, each a constant (or a ramp) deflated at
level 1 (a few MB on disk for 3.5 million rows); a CSV row is the same text but for its time. No test depends
on the machine's speed: the subprocesses' timeouts only guard against a hang.
"""

from __future__ import annotations

import json
import os
import sys
import zipfile

import numpy as np
import pytest
from _progress import run_with_hang_guard
from numpy.lib import format as npy_format

from tecvp_jax.identify import log as log_lib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
META = {"schema": "tecvp-log/1", "controller": "tecvp", "gains_file": "tuned", "robot": None,
        "terrain": {"scenario": None}, "source": {"note": "built by hand"}}
CONSTANTS = {**{c: 2.0 for c in log_lib.TORQUE_COLUMNS}, **{c: 0.4 for c in log_lib.ANGLE_COLUMNS},
             **{c: 0.0 for c in (*log_lib.RATE_COLUMNS, log_lib.WHEEL_COLUMN, *log_lib.GYRO_COLUMNS,
                                 *log_lib.POS_COLUMNS, *log_lib.VEL_COLUMNS)},
             "quat_w": 1.0, "quat_x": 0.0, "quat_y": 0.0, "quat_z": 0.0, "pos_z_m": 0.55}
CHUNK = 1 << 20  # rows written at a time
FIXED_BYTES = 256 << 20  # what reading a log takes beyond its rows' bytes (in the budget's margin at the limit)


def big_npz(path, rows: int, step_s: float = 1e-3) -> str:
    """An NPZ log of ``rows`` rows of a robot standing still, ``step_s`` apart: ``time_s`` float64, every other
    column float32, written entry by entry (deflated at level 1) without holding a column."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        with archive.open("metadata.npy", "w") as member:
            np.lib.format.write_array(member, np.array(json.dumps(META)))
        for column in ("time_s", *CONSTANTS):
            dtype = np.dtype(np.float64 if column == "time_s" else np.float32)
            with archive.open(f"{column}.npy", "w", force_zip64=True) as member:
                npy_format.write_array_header_1_0(member, {"descr": npy_format.dtype_to_descr(dtype),
                                                           "fortran_order": False, "shape": (rows,)})
                constant = None if column == "time_s" else np.full(CHUNK, CONSTANTS[column], dtype).tobytes()
                for start in range(0, rows, CHUNK):
                    n = min(CHUNK, rows - start)
                    if constant is None:
                        member.write((np.arange(start, start + n) * step_s).tobytes())
                    else:
                        member.write(constant[:n * dtype.itemsize])
    return str(path)


def big_csv(path, rows: int, step_s: float = 1e-3) -> str:
    """A CSV log of ``rows`` rows like ``big_npz``'s (the time to 7 decimals, the rest constants)."""
    names = ["time_s", *CONSTANTS]
    rest = "," + ",".join(f"{CONSTANTS[c]:g}" for c in names[1:]) + "\n"
    with open(path, "w") as handle:
        handle.write(f"# tecvp-log/1 {json.dumps(META)}\n{','.join(names)}\n")
        for start in range(0, rows, CHUNK):
            t = np.arange(start, min(start + CHUNK, rows)) * step_s
            handle.write("".join(f"{v:.7f}{rest}" for v in t))
    return str(path)


READER = """
import sys
from tecvp_jax.identify import commands
def peak():
    status = dict(line.split(":", 1) for line in open("/proc/self/status"))
    return int(status["VmPeak"].split()[0]) * 1024
before = peak()
if len(sys.argv) > 1:
    log = commands.read_log(sys.argv[1], None, None)
    print(log.steps, log.torques_nm.shape[0], int(log.pos_m is not None))
print("peak", before, peak())
"""


def _run(argv, budget: int | None = None):
    """``python argv`` in the worktree, its address space limited to ``budget`` bytes (``ulimit -v`` in a shell
    that then runs it: no ``preexec_fn``, which forking this multithreaded process would run)."""
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    command = [sys.executable, *argv]
    if budget is not None:
        command = ["/bin/sh", "-c", f'ulimit -v {budget // 1024} && exec "$@"', "sh", *command]
    return run_with_hang_guard(command, cwd=ROOT, env=env)


@pytest.fixture(scope="module")
def import_peak() -> int:
    """The address space [bytes] of an interpreter that has imported ``tecvp_jax.identify.commands`` (JAX and
    MuJoCo reserve address space at import: the budget is on top of it)."""
    done = _run(["-c", READER])
    assert done.returncode == 0, done.stderr
    return int(done.stdout.split()[-1])


def read_limited(path, import_peak) -> tuple[list[int], int, str]:
    """(steps, rows of the torques, torso logged), the bytes its reading added, stderr: ``path`` read by
    ``commands.read_log`` in a subprocess whose address space is its import's plus ``MEMORY_BUDGET_BYTES``."""
    done = _run(["-c", READER, str(path)], import_peak + log_lib.MEMORY_BUDGET_BYTES)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.split("\n")
    before, after = (int(v) for v in lines[1].split()[1:])
    return [int(v) for v in lines[0].split()], after - before, done.stderr


# ------------------------------------------------------------------------------------------------ logs


def test_the_limits_derive_from_the_budgets_and_the_docs_say_what_the_code_enforces():
    """docs/files.md's table (and docs/identify.md) give the numbers declared in the code."""
    from tecvp_jax.identify import bag
    from tecvp_jax.tuning import config, html_reports

    assert log_lib.MAX_ROWS * log_lib.ROW_BYTES <= log_lib.MEMORY_BUDGET_BYTES
    assert (config.MAX_ROLLOUTS + 1) * (html_reports.GAIN_SET_BYTES + html_reports.CELL_BYTES
                                        + html_reports.ROLLOUT_BYTES) <= html_reports.MEMORY_BUDGET_BYTES
    at_1khz = log_lib.MEMORY_BUDGET_BYTES // (sum(bag.MESSAGE_BYTES.values()) + log_lib.ROW_BYTES)
    with open(os.path.join(ROOT, "docs", "files.md")) as handle:
        table = handle.read()
    with open(os.path.join(ROOT, "docs", "identify.md")) as handle:
        identify = handle.read()
    for text in (f"{log_lib.MAX_ROWS:,} rows ({log_lib.MAX_ROWS / 60_000:.0f} minutes at 1 kHz)",
                 f"memory budget of {log_lib.MEMORY_BUDGET_BYTES >> 30} GiB at {log_lib.ROW_BYTES} bytes a row",
                 f"more than {log_lib.RESAMPLE_NOTICE_FACTOR:g} x said",
                 "{}, {}, {} and {} bytes a joint_states, command, imu and pose message".format(*bag.MESSAGE_BYTES.values()),
                 f"about {at_1khz // 100_000 * 100_000:,} messages a topic at 1 kHz",
                 f"results.csv {html_reports.MAX_RESULTS_BYTES >> 30} GiB",
                 f"memory budget of {html_reports.MEMORY_BUDGET_BYTES >> 30} GiB at {html_reports.GAIN_SET_BYTES:,}, "
                 f"{html_reports.CELL_BYTES:,} and {html_reports.ROLLOUT_BYTES} bytes each",
                 f"{config.MAX_ROLLOUTS + 1:,} gain sets on one scenario fits",
                 f"every JSON document {html_reports.MAX_BYTES >> 20} MiB"):
        assert text in table, text
    assert "`MAX_ROWS` ({})".format(f"{log_lib.MAX_ROWS:_}".replace("_", " ")) in identify
    assert f"at most {log_lib.MAX_ROWS} ({log_lib.MEMORY_BUDGET_BYTES >> 30} GiB of memory" in identify


def test_an_npz_log_at_the_row_limit_is_read_within_the_memory_budget(tmp_path, import_peak):
    """MAX_ROWS rows on the grid (float32 columns, as a logger writes them): read within the budget, where a
    log of that size took 1,000 bytes a row (each column as read, as a table of float64 and then the log)."""
    path = big_npz(tmp_path / "limit.npz", log_lib.MAX_ROWS)
    shape, added, err = read_limited(path, import_peak)
    assert shape == [log_lib.MAX_ROWS, log_lib.MAX_ROWS, 1]
    assert added <= log_lib.MAX_ROWS * log_lib.ROW_BYTES, added
    assert err == ""


@pytest.mark.parametrize("rows", [log_lib.MAX_ROWS // 4, pytest.param(log_lib.MAX_ROWS, marks=pytest.mark.slow)])
def test_a_csv_log_at_the_row_limit_is_resampled_within_the_memory_budget(tmp_path, import_peak, rows):
    """Rows 0.998 ms apart: every column as read and on the grid (the CSV's worst case, which sets ROW_BYTES).
    At the limit (slow: 3.5 million lines parsed) within the budget; at a quarter of it (quick) within ROW_BYTES a
    row and what the work takes whatever its size (glibc's arenas for the threads that work, the blocks read)."""
    path = big_csv(tmp_path / "limit.csv", rows, 0.998e-3)
    fixed = 0 if rows == log_lib.MAX_ROWS else FIXED_BYTES
    done = _run(["-c", READER, str(path)], import_peak + rows * log_lib.ROW_BYTES + fixed)
    assert done.returncode == 0, done.stderr[-3000:]
    steps, grid_rows, torso = (int(v) for v in done.stdout.split()[:3])
    assert steps == grid_rows == int((rows - 1) * 0.998) + 1 and torso == 1
    assert done.stderr == ""  # a row count changed by 0.2 % is not worth a note


def test_a_short_log_resampled_onto_the_row_limit_is_read_within_the_budget_and_said(tmp_path, import_peak):
    """1,000 rows spanning MAX_ROWS rows of the 1 ms grid: interpolated within the budget, and a note says so
    before the work that follows (it said nothing and ran on for minutes)."""
    step = (log_lib.MAX_ROWS - 1) * 1e-3 / 999
    path = big_npz(tmp_path / "sparse.npz", 1000, step)
    (steps, _, _), added, err = read_limited(path, import_peak)
    assert log_lib.MAX_ROWS - 1 <= steps <= log_lib.MAX_ROWS
    assert added <= log_lib.MAX_ROWS * log_lib.ROW_BYTES, added
    assert err == (f"tecvp: note: sparse.npz: 1000 rows, one every {step * 1e3:.4g} ms on average, resampled onto "
                   f"the 1 ms control period: {steps} rows\n")


@pytest.mark.parametrize("rows, expected", [
    (10_000_000, "big.npz: column time_s has 10000000 rows; at most 3500000 (2 GiB of memory at 600 bytes a row)"),
    (log_lib.MAX_ROWS + 1, "big.npz: column time_s has 3500001 rows; at most 3500000"),
])
def test_an_npz_log_beyond_the_row_limit_is_refused_in_one_line_before_its_data(tmp_path, import_peak, rows,
                                                                                 expected):
    """The issue's log of exactly 1e7 rows (the limit then; it allocated 3.87 GiB and ended in a traceback),
    and one row over today's: refused from the entries' headers, within the budget."""
    path = big_npz(tmp_path / "big.npz", rows)
    done = _run(["-m", "tecvp_jax.cli", "identify", path, "--params", "payload_kg", "--out", str(tmp_path / "out")],
                import_peak + log_lib.MEMORY_BUDGET_BYTES)
    assert done.returncode == 2, done.stderr[-3000:]
    assert done.stderr.startswith(f"tecvp: error: {expected}") and done.stderr.count("\n") == 1, done.stderr
    assert not os.path.exists(tmp_path / "out")


def _log_columns(rows: int, step_s: float = 1e-3, time_dtype=np.float64) -> dict:
    cols = {"time_s": (np.arange(rows) * step_s).astype(time_dtype)}
    cols.update({c: np.full(rows, v) for c, v in CONSTANTS.items()})
    return cols


@pytest.mark.parametrize("time_dtype", [np.float64, np.uint64])
def test_a_log_resampled_to_many_more_rows_gets_a_note_on_stderr(tmp_path, capsys, time_dtype):
    """1,000 rows 1 s apart (float or uint64 seconds): 999,001 rows on the 1 ms grid, said in one line."""
    np.savez(tmp_path / "slow.npz", metadata=np.array(json.dumps(META)), **_log_columns(1000, 1, time_dtype))
    log = log_lib.read_npz(str(tmp_path / "slow.npz"))
    assert log.steps == 999_001
    assert capsys.readouterr().err == ("tecvp: note: slow.npz: 1000 rows, one every 1000 ms on average, resampled "
                                       "onto the 1 ms control period: 999001 rows\n")


def test_a_log_resampled_to_far_fewer_rows_gets_a_note_and_a_jittered_one_none(capsys):
    cols = _log_columns(3000, 0.25e-3)  # 4 kHz: 750 rows at 1 ms
    assert log_lib.from_columns("fast.npz", cols, META).steps == 750
    assert capsys.readouterr().err.startswith("tecvp: note: fast.npz: 3000 rows, one every 0.25 ms on average")
    cols = _log_columns(3000, 0.998e-3)  # resampled, 6 rows fewer
    assert log_lib.from_columns("jitter.npz", cols, META).steps == 2994
    cols = _log_columns(3000, 0.5e-3)  # 2 kHz: half the rows, not more than a factor 2
    assert log_lib.from_columns("half.npz", cols, META).steps == 1500
    assert capsys.readouterr().err == ""


def test_the_logs_of_one_command_share_the_row_limit(tmp_path, capsys, monkeypatch):
    """Two logs of 600 rows with a limit of 1,000: the second is refused naming what the first holds."""
    from tecvp_jax import cli

    monkeypatch.setattr(log_lib, "MAX_ROWS", 1000)
    paths = []
    for name in ("a.npz", "b.npz"):
        np.savez(tmp_path / name, metadata=np.array(json.dumps(META)), **_log_columns(600))
        paths.append(str(tmp_path / name))
    rc = cli.main(["identify", *paths, "--params", "payload_kg", "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith("tecvp: error: b.npz: 600 rows; at most 400: the logs before it hold 600 of the 1000 rows "
                          "that one command's logs hold together (2 GiB of memory at 600 bytes a row)"), err


def test_the_reader_gives_the_values_it_did_before(tmp_path):
    """The column-by-column reader against the table it replaced: on the grid, jittered and slower logs."""
    rng = np.random.default_rng(0)
    for step in (1e-3, 0.9995e-3, 4e-3):
        cols = _log_columns(400, step)
        cols["time_s"] = cols["time_s"] + (rng.uniform(0, 1e-5, 400) if step != 1e-3 else 0)
        for c in (*log_lib.ANGLE_COLUMNS, *log_lib.RATE_COLUMNS, *log_lib.TORQUE_COLUMNS):
            cols[c] = rng.uniform(-1, 1, 400)
        q = rng.normal(size=(400, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        cols.update(dict(zip(log_lib.QUAT_COLUMNS, q.T)))
        log = log_lib.from_columns("x.npz", cols, META)
        grid = cols if step == 1e-3 else log_lib.resample_columns(cols, 1e-3)
        assert np.array_equal(log.time_s, grid["time_s"])
        for name, column in log.columns().items():
            if name not in log_lib.QUAT_COLUMNS:
                assert np.array_equal(column, grid[name]), name
        quat = np.column_stack([grid[c] for c in log_lib.QUAT_COLUMNS])
        assert np.array_equal(log.quat, quat / np.linalg.norm(quat, axis=1, keepdims=True))


# ------------------------------------------------------------------------------------------------ CSV words


def test_a_csv_log_with_a_byte_order_mark_is_read(tmp_path):
    """Excel writes UTF-8 CSV with a byte order mark (and CRLF line endings): the same log as without."""
    cols = _log_columns(200)
    lines = [f"# tecvp-log/1 {json.dumps(META)}", ",".join(cols)]
    lines += [",".join(f"{v:.17g}" for v in row) for row in np.column_stack(list(cols.values()))]
    (tmp_path / "plain.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "excel.csv").write_bytes(b"\xef\xbb\xbf" + ("\r\n".join(lines) + "\r\n").encode())
    plain, excel = (log_lib.read_csv(str(tmp_path / n)) for n in ("plain.csv", "excel.csv"))
    for name, column in plain.columns().items():
        assert np.array_equal(excel.columns()[name], column), name
    assert excel.metadata == plain.metadata


def test_a_csv_logs_bad_metadata_is_reported_on_line_1(tmp_path):
    cols = _log_columns(20)
    header = ",".join(cols)
    (tmp_path / "cut.csv").write_text('# tecvp-log/1 {"schema": "tecvp-log/1",\n' + header + "\n")
    with pytest.raises(log_lib.LogError, match=r"^cut.csv: metadata: not valid JSON \(line 1: Expecting property name"):
        log_lib.read_csv(str(tmp_path / "cut.csv"))


# ----------------------------------------------------------------------------------------------- tecvp report

SWEEP = os.path.join(ROOT, "tests", "data", "report_runs", "sweep")
REPORT = """
import sys
from tecvp_jax import cli
rc = cli.main(["report", sys.argv[1]])
status = dict(line.split(":", 1) for line in open("/proc/self/status"))
print("peak", int(status["VmPeak"].split()[0]) * 1024)
sys.exit(rc)
"""


def sweep_folder(folder, gain_sets: int, slopes: int = 1, draws: int = 1) -> str:
    """A copy of the committed tiny sweep whose results.csv holds ``gain_sets`` x ``slopes`` x ``draws`` rollouts
    (its first row's values, renumbered), written a block of rows at a time."""
    import shutil

    os.makedirs(folder)
    for name in ("best_gains.json", "provenance.json"):
        shutil.copy(os.path.join(SWEEP, name), folder)
    with open(os.path.join(SWEEP, "summary.json")) as handle:
        summary = json.load(handle)
    summary["slopes_deg"] = [float(k) for k in range(slopes)]
    summary["rollouts"] = gain_sets * slopes * draws  # what results.csv holds: the report checks the count
    with open(os.path.join(folder, "summary.json"), "w") as handle:
        json.dump(summary, handle)
    with open(os.path.join(SWEEP, "results.csv")) as handle:
        header, first = handle.readline(), handle.readline().rstrip("\n").split(",")
    tail = ",".join(first[7:])
    with open(os.path.join(folder, "results.csv"), "w") as handle:
        handle.write(header)
        for g in range(gain_sets):
            handle.write("".join(f"{g},{g + 1},0,wheeled_slope,all,{k},{d},{tail}\n"
                                 for k in range(slopes) for d in range(draws)))
    return str(folder)


@pytest.fixture(scope="module")
def report_peak(tmp_path_factory) -> int:
    """The address space [bytes] of ``tecvp report`` on the committed tiny sweep (JAX, MuJoCo and Bokeh
    imported): the budgets below are on top of it."""
    folder = sweep_folder(tmp_path_factory.mktemp("tiny") / "sweep", 3)
    done = _run(["-c", REPORT, folder])
    assert done.returncode == 0, done.stderr
    return int(done.stdout.split()[-1])


def test_a_large_results_csv_of_few_gain_sets_is_streamed(tmp_path, report_peak):
    """150,000 rollouts of 3 gain sets (47 MB): the report takes under 64 MiB more than the tiny sweep's, where
    it read every row as a dict (17 bytes of memory a byte of the file: 510 MB ended in MemoryError at 6.5 GB)."""
    folder = sweep_folder(tmp_path / "big", 3, 1, 50_000)
    assert os.path.getsize(os.path.join(folder, "results.csv")) > 45e6
    done = _run(["-c", REPORT, folder], report_peak + (64 << 20))
    assert done.returncode == 0, done.stderr[-3000:]
    assert 'gain sets</th>' in open(os.path.join(folder, "report.html")).read()


def test_the_reports_costs_cover_many_gain_sets(tmp_path, report_peak):
    """20,000 gain sets on 2 slopes: the page is built within what the budget's figures say they cost."""
    from tecvp_jax.tuning import html_reports

    folder = sweep_folder(tmp_path / "many", 20_000, 2)
    cost = 20_000 * (html_reports.GAIN_SET_BYTES + 2 * html_reports.CELL_BYTES + 2 * html_reports.ROLLOUT_BYTES)
    done = _run(["-c", REPORT, folder], report_peak + cost)
    assert done.returncode == 0, done.stderr[-3000:]
    assert int(done.stdout.split()[-1]) - report_peak <= cost


def test_a_results_csv_beyond_the_reports_budget_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    from tecvp_jax import cli
    from tecvp_jax.tuning import html_reports

    folder = sweep_folder(tmp_path / "many", 100, 2)
    monkeypatch.setattr(html_reports, "MEMORY_BUDGET_BYTES", 50 * 4000)
    assert cli.main(["report", folder]) == 2
    err = capsys.readouterr().err
    assert err == (f"tecvp: error: DIR: {folder}/results.csv: 50 gain sets, 99 (gain set, scenario) pairs and 99 "
                   "rollouts by line 100: more than the 0.000186265 GiB a report holds (2000 bytes a gain set, 1000 "
                   "a pair, 32 a rollout)\n")
    assert not os.path.exists(os.path.join(folder, "report.html"))


def test_a_results_csv_cut_short_or_too_large_is_refused_naming_the_file_and_line(tmp_path, capsys):
    from tecvp_jax import cli
    from tecvp_jax.tuning import html_reports

    folder = sweep_folder(tmp_path / "cut", 3)
    path = os.path.join(folder, "results.csv")
    with open(path) as handle:
        text = handle.read()
    with open(path, "w") as handle:
        handle.write(text[:-200])
    assert cli.main(["report", folder]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"tecvp: error: DIR: {path}: line 4: the row ends at column ") and " of 59: no cell" in err, err
    with open(path, "w") as handle:
        handle.write(text.replace("\n1,2,0,", "\nx,2,0,"))
    assert cli.main(["report", folder]) == 2
    assert capsys.readouterr().err == f"tecvp: error: DIR: {path}: line 3, column 'gain_set': must be an integer, got 'x'\n"
    os.truncate(path, html_reports.MAX_RESULTS_BYTES + 1)  # sparse: nothing written
    assert cli.main(["report", folder]) == 2
    assert capsys.readouterr().err == (f"tecvp: error: DIR: {path}: {html_reports.MAX_RESULTS_BYTES + 1} bytes, more "
                                       f"than the {html_reports.MAX_RESULTS_BYTES} a report reads\n")
