"""smcde's key (issue 31, points 2 and 8): it cannot hang a command, be a link, be
shared or be replaced by others; every refusal is one line with the fix."""

from __future__ import annotations

import os
import stat
import threading

import pytest

from smcde.cli import main
from smcde.errors import SmcdeError
from smcde.files import seal

from .conftest import short


@pytest.fixture
def state(tmp_path, monkeypatch):
    """A fresh state folder (mode 0700) and no key cached in this process."""
    folder = tmp_path / "state"
    folder.mkdir(mode=0o700)
    monkeypatch.setenv(seal.KEY_ENV, str(folder))
    monkeypatch.setattr(seal, "_KEY", [])
    return folder


def _key(state):
    """user_key() in a thread, so that a hang fails the test instead of stopping it."""
    box = {}

    def run():
        try:
            box["key"] = seal.user_key()
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            box["error"] = exc
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(10)
    assert not thread.is_alive(), "reading the key hangs"
    if "error" in box:
        raise box["error"]
    return box["key"]


def test_the_key_is_made_private_once_and_read_back(state):
    key = _key(state)
    st = os.lstat(state / "key")
    assert len(key) == 32 and stat.S_IMODE(st.st_mode) == 0o600 and st.st_nlink == 1
    assert (state / "key").read_bytes() == key
    seal._KEY.clear()
    assert _key(state) == key  # the next process reads the same key
    assert sorted(os.listdir(state)) == ["key"]  # no temporary file left


def test_a_fifo_key_is_refused_without_hanging(state):
    os.mkfifo(state / "key", 0o600)
    with pytest.raises(SmcdeError, match=r"key .*key is not a regular file .*: remove it and "
                                         "smcde makes a new one"):
        _key(state)


@pytest.mark.parametrize("make, match", [
    (lambda d: os.symlink(d / "real", d / "key"), "is a symbolic link"),
    (lambda d: os.link(d / "real", d / "key"), r"is a hard link \(2 names"),
    (lambda d: (os.rename(d / "real", d / "key"), os.chmod(d / "key", 0o644)),
     r"can be read or written by others \(mode -rw-r--r--\).*chmod 600"),
    (lambda d: (os.rename(d / "real", d / "key"), os.truncate(d / "key", 31)),
     "holds 31 bytes, not 32"),
    (lambda d: os.mkdir(d / "key"), "is not a regular file"),
])
def test_a_key_that_is_not_a_private_file_of_one_name_is_refused(state, make, match):
    fd = os.open(state / "real", os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, os.urandom(32))
    os.close(fd)
    make(state)
    with pytest.raises(SmcdeError, match=match):
        _key(state)


def test_a_hard_link_being_made_by_another_process_is_not_mistaken(state):
    """The key is made as a temporary file then linked: for an instant it has two names,
    the second a `.key.*` temporary of the same folder; that is not a shared key."""
    fd = os.open(state / ".key.123.abcd", os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, os.urandom(32))
    os.close(fd)
    os.link(state / ".key.123.abcd", state / "key")
    assert _key(state) == (state / "key").read_bytes()


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o722])
def test_a_state_folder_others_can_write_is_refused_with_the_fix(state, mode):
    os.chmod(state, mode)
    with pytest.raises(SmcdeError, match=rf"state folder {state} can be written by others "
                                         rf"\(mode {stat.filemode(stat.S_IFDIR | mode)}\).*"
                                         rf"chmod go-w {state}"):
        _key(state)
    assert not (state / "key").exists()  # refused before a key was made there


def test_a_state_folder_others_can_only_read_is_accepted(state):
    os.chmod(state, 0o755)
    assert len(_key(state)) == 32


def test_the_cli_refuses_a_fifo_key_with_one_line(state, tmp_path, capsys):
    os.mkfifo(state / "key", 0o600)
    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor", 0.05).to_toml())
    box = {}
    thread = threading.Thread(target=lambda: box.update(code=main(
        ["simulate", str(path), "--out", str(tmp_path / "out"), "--no-trajectory"])),
        daemon=True)
    thread.start()
    thread.join(60)
    assert not thread.is_alive(), "the command hangs on a FIFO key"
    err = capsys.readouterr().err
    assert box["code"] == 1 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "is not a regular file" in err
