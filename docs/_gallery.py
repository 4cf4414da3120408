"""The gallery's settings for the examples it executes (imported by conf.py by name)."""

import tempfile
from pathlib import Path

#: every example the gallery executes, with small settings; files go to a temporary folder
ARGV = {
    "route_montage.py": ["--frames", "12", "--size", "120", "214", "--show"],
}


def reset_argv(gallery_conf, script_vars):
    """The command-line arguments of an example run by the gallery."""
    name = Path(script_vars["src_file"]).name
    out = Path(tempfile.mkdtemp(prefix="spacp-gallery-"))
    args = list(ARGV.get(name, []))
    if name == "route_montage.py":
        args += ["--out", str(out / "route_montage.png")]
    return args
