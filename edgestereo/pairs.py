"""The stereo pairs ``edgestereo predict`` is given, and the names of their outputs.

Names never collide: each pair is named after its left image's path relative to the common
folder of all the left images, without the suffix (a Middlebury list ``*/im0.png`` gives
``Adirondack/im0``, ``Piano/im0``, ...; FlyingThings3D ``A/0000/left/0006``); a suffix stays where
two images differ only in it, and a pair listed twice gets its line number. Standard library
only (the command line's help imports this).
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".bmp", ".tif", ".tiff")
KITTI_FRAME = re.compile(r"^(\d{6})_(10|11)$")


class PairError(ValueError):
    """The pairs asked for cannot be found or named (the message says where)."""


@dataclass(frozen=True)
class Pair:
    name: str  # output name, relative (may hold '/')
    left: str
    right: str
    where: str  # for messages: "FILE:LINE" or the left path


def unique_names(lefts: list[str], lines: list[int] | None = None) -> list[str]:
    """One distinct output name per left image path (see the module docstring)."""
    if not lefts:
        return []
    absolute = [os.path.abspath(p) for p in lefts]
    root = os.path.dirname(absolute[0]) if len(absolute) == 1 else os.path.commonpath(absolute)
    if len(absolute) > 1 and root in absolute:  # every path the same file
        root = os.path.dirname(root)
    rel = [Path(os.path.relpath(p, root)).as_posix() for p in absolute]
    names = [os.path.splitext(r)[0] for r in rel]
    files: dict = {}
    for n, r in zip(names, rel):
        files.setdefault(n, set()).add(r)
    names = [r if len(files[n]) > 1 else n for n, r in zip(names, rel)]  # a.png and a.jpg: keep the suffix
    seen: dict = {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
    out = []
    for i, n in enumerate(names):
        if seen[n] > 1:  # the same image listed twice: the line tells them apart
            n = f"{n}_line{lines[i] if lines else i + 1}"
        out.append(n)
    return out


def pairs_from_list(list_file, root=None) -> list[Pair]:
    """``LEFT RIGHT`` or ``LEFT RIGHT DISPARITY`` lines (GwcNet/AANet lists; the third column, the
    ground truth, is not needed to predict), paths relative to ``root`` (default: the list
    file's folder). Blank lines and ``#`` comments are skipped."""
    path = Path(list_file)
    try:
        text = path.read_text()
    except OSError as exc:
        raise PairError(f"--list {list_file}: cannot read it ({exc.strerror or exc})") from None
    base = Path(root) if root is not None else path.parent
    entries = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        if len(parts) not in (2, 3):
            raise PairError(f"{list_file}:{n}: expected 'LEFT RIGHT' or 'LEFT RIGHT DISPARITY', got {line!r}")
        entries.append((n, str(base / parts[0]), str(base / parts[1])))
    if not entries:
        raise PairError(f"{list_file}: no pairs listed")
    names = unique_names([e[1] for e in entries], [e[0] for e in entries])
    return [Pair(name, left, right, f"{list_file}:{n}") for name, (n, left, right) in zip(names, entries)]


def pairs_from_folders(left_dir, right_dir, all_frames: bool = False) -> tuple[list[Pair], list[str]]:
    """Images of ``left_dir`` matched by file name in ``right_dir``; returns ``(pairs, skipped)``.

    In a KITTI folder (every name ``NNNNNN_10`` or ``NNNNNN_11``) only the ``_10`` frames are
    paired (the ones the benchmark scores) unless ``all_frames``; ``skipped`` names the others.
    """
    files = sorted(f for f in os.listdir(left_dir) if f.lower().endswith(IMAGE_SUFFIXES))
    if not files:
        raise PairError(f"{left_dir}: no images ({', '.join(IMAGE_SUFFIXES)})")
    skipped: list[str] = []
    stems = [os.path.splitext(f)[0] for f in files]
    if not all_frames and all(KITTI_FRAME.match(s) for s in stems):
        skipped = [f for f, s in zip(files, stems) if s.endswith("_11")]
        files = [f for f, s in zip(files, stems) if s.endswith("_10")]
    missing = [f for f in files if not os.path.isfile(os.path.join(right_dir, f))]
    if missing:
        raise PairError(f"{len(missing)} left image(s) have no right image of the same name in {right_dir}, "
                        f"e.g. {missing[0]}")
    lefts = [os.path.join(left_dir, f) for f in files]
    names = unique_names(lefts)
    return [Pair(n, lp, os.path.join(right_dir, f), lp) for n, lp, f in zip(names, lefts, files)], skipped


def kitti_submission_name(name: str) -> str:
    """``NNNNNN_10`` for a pair named after a KITTI ``_10`` frame, else :class:`PairError`."""
    stem = name.rsplit("/", 1)[-1]
    m = KITTI_FRAME.match(stem)
    if m is None or m.group(2) != "10":
        raise PairError(f"--kitti-submission: {name!r} is not a KITTI frame NNNNNN_10 (the benchmark scores "
                        f"only those); give the testing/image_2 (2015) or colored_0 (2012) folder")
    return stem
