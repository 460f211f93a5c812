"""`sgbot gui` on the command line: bad arguments are one line and exit 2, the server binds to this
machine unless told otherwise (and warns then), and the real command serves the page's API."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

from sgbot.cli.main import main


@pytest.mark.parametrize(
    "argv, words",
    [
        ([], "--scene (with --data) or --rgb"),
        (["--scene", "s", "--rgb", "a.png"], "not both"),
        (
            ["--rgb", "a.png", "--depth", "a.png", "--intrinsics", "K.json", "--segmenter", "ground-truth"],
            "simulator's masks",
        ),
        (["--scene", "/nowhere/scene_00001"], "not a scene folder"),
        (["--port", "0", "--scene", "x"], "--port: expected 1..65535"),
        (["--rgb", "missing.png", "--depth", "missing.png", "--intrinsics", "missing.json"], "missing"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["gui", "--no-browser", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sgbot gui: error: ") and words in err, err


def test_another_host_than_this_machine_is_served_with_a_warning(monkeypatch, capsys):
    import uvicorn

    from sgbot.gui import server

    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append(kw))
    server.serve(object(), host="0.0.0.0", port=8123, open_browser=False)
    server.serve(object(), port=8124, open_browser=False)
    err = capsys.readouterr().err
    assert "warning: serving on 0.0.0.0" in err and err.count("warning") == 1
    assert [c["host"] for c in calls] == ["0.0.0.0", "127.0.0.1"]
    assert server.allowed_hosts("127.0.0.1") == ["127.0.0.1", "localhost", "[::1]"]
    assert (
        server.allowed_hosts("0.0.0.0") is None and server.page_url("0.0.0.0", 80) == "http://127.0.0.1:80/"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_command_serves_the_api_on_this_machine(tmp_path):
    from sgbot.data import generate_dataset
    from sgbot.data.generate import GenerationConfig

    data = tmp_path / "data"
    generate_dataset(
        data, GenerationConfig(scenes=1, test=0, seed=4, width=96, height=72, max_objects=3), progress=False
    )
    port = _free_port()
    argv = [
        sys.executable,
        "-m",
        "sgbot",
        "gui",
        "--data",
        str(data),
        "--scene",
        "scene_00000",
        "--no-browser",
        "--port",
        str(port),
        "--out",
        str(tmp_path / "work"),
    ]
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ)
    )
    try:
        url, answer, end = f"http://127.0.0.1:{port}/api/scene", None, time.time() + 90
        while answer is None and time.time() < end and proc.poll() is None:
            try:
                with urllib.request.urlopen(url, timeout=5) as r:
                    answer = json.loads(r.read())
            except (urllib.error.URLError, ConnectionError):
                time.sleep(0.3)
        assert answer is not None, proc.stdout.read() if proc.poll() is not None else "no answer"
        assert answer["name"] == "scene_00000" and answer["objects"]
        request = urllib.request.Request(url, headers={"Host": "attacker.example"})
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(request, timeout=5)
        refused.value.close()
        assert refused.value.code == 400  # another site's name for this address (DNS rebinding) is refused
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert f"open http://127.0.0.1:{port}/" in out
