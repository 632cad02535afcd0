"""An out-of-range known size names the setting and the registry's range (artist finding 7):
not "the landmarks do not fit", in the runtime (Settings.validate) and on the command line."""

import subprocess
from pathlib import Path

import pytest

from facesketch.core import known_size, options, reconstruct

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"


def _range(opt):
    lo, hi = opt.limits
    return f"{lo:g}..{hi:g} mm"


def test_validate_names_the_setting_and_range():
    with pytest.raises(ValueError) as e:
        reconstruct.Settings(ipd_mm=30.0).validate()
    msg = str(e.value)
    assert "--ipd-mm" in msg and "30 mm" in msg and _range(options.IPD_MM) in msg, msg
    assert "landmarks" not in msg
    with pytest.raises(ValueError, match=rf"--face-width-mm\) 400 mm is outside "
                                         rf"{_range(options.FACE_WIDTH_MM)}"):
        reconstruct.Settings(face_width_mm=400.0).validate()
    lo, hi = options.IPD_MM.limits
    for ok in (lo, hi, (lo + hi) / 2):
        reconstruct.Settings(ipd_mm=ok).validate()  # the limits are inclusive
    for bad in (float("nan"), True, "x"):
        with pytest.raises(ValueError, match="ipd-mm"):
            known_size.check_size(options.IPD_MM, bad)


def test_cli_names_the_flag_and_range():
    r = subprocess.run([str(REPO / "tools" / "facesketch"), "reconstruct", str(EXAMPLE), "--out",
                        "/tmp/fs-known-size-never", "--ipd-mm", "30"], capture_output=True,
                       text=True)
    err = r.stderr.strip()
    assert r.returncode == 2 and len(err.splitlines()) == 1, (r.returncode, err)
    assert "--ipd-mm" in err and "30 mm" in err and _range(options.IPD_MM) in err, err
    assert "landmarks do not fit" not in err
