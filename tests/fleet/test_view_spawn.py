"""`fleet up --view` / `fleet run --view` print the view's address only once the page answers there, and say why
when it does not (fleet.view.wait_serving), with real child processes."""

from __future__ import annotations

import socket
import subprocess
import sys

from fleet import view


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def child(code: str, run_dir) -> subprocess.Popen:
    with (run_dir / "view.log").open("ab") as log:
        return subprocess.Popen([sys.executable, "-c", code], stdout=log, stderr=subprocess.STDOUT)


def test_a_view_is_ready_once_its_port_answers_not_before(tmp_path):
    port = free_port()
    # Listens only after a second, as a view does after its imports.
    proc = child(f"import socket, time; time.sleep(1.0); s = socket.create_server(('127.0.0.1', {port})); "
                 "time.sleep(30)", tmp_path)  # fmt: skip
    try:
        url = f"http://127.0.0.1:{port}/"
        assert view.wait_serving(proc, url, 0.3, tmp_path).startswith("the view was not serving")
        assert view.wait_serving(proc, url, 20.0, tmp_path) is None
    finally:
        proc.kill()
        proc.wait()


def test_a_view_that_exits_is_reported_with_the_end_of_its_log(tmp_path):
    # As a view whose port is taken ends: viser's error on its output, exit 1.
    proc = child("import sys; print('OSError: [Errno 98] Address already in use'); sys.exit(1)", tmp_path)
    problem = view.wait_serving(proc, f"http://127.0.0.1:{free_port()}/", 20.0, tmp_path)
    assert problem.startswith("the view exited (1)") and "Address already in use" in problem, problem
