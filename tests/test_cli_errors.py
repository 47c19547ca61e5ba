"""Clear errors, never tracebacks (issue 10 §9): the core CLI on damaged ``.npz`` files and on a
scene whose image cannot fit in memory; ``Scene.validate`` refuses such a resolution with its
estimate."""
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from core.analytic import moving_square
from core.scene import SceneError, image_memory, physical_memory
from core.scenefile import FORMAT, load_scene, save_scene


def _good(path):
    save_scene(path, moving_square("x").scene(fd_step=0.01))
    return path.read_bytes()


def _flip_inside_member(path, data):
    """XOR 8 bytes in the middle of the largest member's compressed data (zlib sees garbage)."""
    with zipfile.ZipFile(path) as zf:
        big = max(zf.infolist(), key=lambda i: i.compress_size)
    start = big.header_offset + 30 + len(big.filename.encode()) + len(big.extra) + big.compress_size // 2
    c = bytearray(data)
    for i in range(start, start + 8):
        c[i] ^= 0xFF
    return bytes(c)


def make_damaged(tmp_path, kind):
    """One damaged scene file per kind; each raised something else than SceneError before."""
    good = _good(tmp_path / "good.npz")
    p = tmp_path / f"{kind}.npz"
    if kind == "empty":                                      # EOFError
        p.write_bytes(b"")
    elif kind == "truncated":                                # BadZipFile
        p.write_bytes(good[: len(good) // 2])
    elif kind == "corrupt":                                  # zlib.error
        p.write_bytes(_flip_inside_member(tmp_path / "good.npz", good))
    elif kind == "no_header":                                # KeyError
        np.savez(p, format=np.array(FORMAT), version=np.array(1))
    elif kind == "bad_json":                                 # JSONDecodeError
        np.savez(p, format=np.array(FORMAT), version=np.array(1), header=np.array("{not json"),
                 background=np.zeros(3))
    elif kind == "huge_resolution":                          # MemoryError
        s = moving_square("x").scene(fd_step=0.01)
        s.camera.resolution_x = 10 ** 9
        save_scene(p, s)
    return p


KINDS = ["empty", "truncated", "corrupt", "no_header", "bad_json", "huge_resolution"]


@pytest.mark.parametrize("kind", KINDS)
def test_load_scene_names_the_file_and_the_damage(tmp_path, kind):
    p = make_damaged(tmp_path, kind)
    with pytest.raises(SceneError) as e:
        load_scene(p)
    msg = str(e.value)
    assert str(p) in msg
    if kind == "huge_resolution":
        assert "resolution 1000000000 x 32" in msg and "GB" in msg
    elif kind == "empty":
        assert "empty" in msg
    else:
        assert "corrupt" in msg or "malformed" in msg or "not a readable" in msg, msg


@pytest.mark.parametrize("cmd", ["render", "report"])
@pytest.mark.parametrize("kind", KINDS)
def test_cli_gives_one_clear_message_and_a_nonzero_status(tmp_path, kind, cmd):
    p = make_damaged(tmp_path, kind)
    r = subprocess.run([sys.executable, "-m", "core", cmd, str(p), "--spp", "1",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(p) in lines[0], r.stderr
    assert not (tmp_path / "out").exists()                   # nothing written


def test_validate_refuses_an_image_that_cannot_fit_and_accepts_full_hd():
    have = physical_memory()
    if have is None:
        pytest.skip("the OS does not report its physical memory")
    s = moving_square("x").scene()
    s.camera.resolution_x, s.camera.resolution_y = 1920, 1080
    s.validate()
    assert image_memory(1920, 1080) == 2 * 24 * 1920 * 1080
    side = int((have / 48) ** 0.5) + 2                       # just over the machine's memory
    s.camera.resolution_x = s.camera.resolution_y = side
    with pytest.raises(SceneError, match=r"camera 'Camera': resolution \d+ x \d+ needs at least .* GB"):
        s.validate()
