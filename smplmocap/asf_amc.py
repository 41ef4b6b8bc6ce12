"""Acclaim ASF skeletons and AMC motions: reading, writing and forward kinematics.

File format: an ASF holds ``:units``, ``:root``, ``:bonedata`` and
``:hierarchy``; an AMC holds frames, each a frame-number line followed by one ``name v1 v2 ...``
line per bone that has dofs, values in that bone's ``dof`` order, bones in any order.

Reading copes with what real files contain: keywords in any case, CRLF or LF, ``#`` comments
anywhere (a ``#`` starts a comment to the end of the line), bytes that are not UTF-8 (decoded as
Latin-1), ``inf`` limits, ``tx ty tz l`` dofs, any axis order, ``:RADIANS`` / ``angle rad``,
exponent floats and angles far outside +-180 degrees. Bad input raises
:class:`~smplmocap.errors.AcclaimParseError` naming the file and the 1-based line.

Kinematics (the CMU player's convention; column vectors, ``R @ v``):

- ``C_b`` = rotation from the bone's ``axis a b c ORDER`` line: ``a b c`` are the angles about X,
  Y and Z, applied in ``ORDER`` about fixed axes (``XYZ`` -> Rz(c) Ry(b) Rx(a), ``ZYX`` ->
  Rx(a) Ry(b) Rz(c)). ``Bone.axis`` stores them in ``ORDER`` order so that
  ``Bone.C == euler_to_rotmats(bone.axis, bone.axis_order)``.
- ``M_b`` = rotation from the frame's rotational dof values in dof order (``rx rz`` -> Rz Rx);
- ``L_b = C_b M_b C_b^-1`` is the bone's rotation relative to its parent, in world-aligned axes;
- ``W_b = W_parent L_b`` is its world rotation; the far end is at
  ``parent far end + W_b (length_b * scale * direction_b)``.
- Root: ``C_root`` from ``orientation`` (angles about X, Y, Z) in the root ``axis`` order;
  ``M_root`` from the RX RY RZ channels applied in the sequence they have in the root ``order``
  (VICON/CMU ASF notes: ``order`` gives "the sequence in which root rotations are calculated
  about fixed, global axes", ``axis`` the sequence for the pre-set ``orientation``). CMU files
  have ``order TX TY TZ RX RY RZ``, ``axis XYZ`` and zero orientation, so both readings agree
  there. The root position is ``(position + (TX, TY, TZ)) * scale``.
- Translation dofs on other bones (rare; not in CMU files): ``tx ty tz`` move the bone's start
  (its joint) by ``W_parent C_b (tx, ty, tz) * scale`` from the parent's far end, that is along
  the bone's own axes before its rotation; ``l`` adds to the bone's length.
- ``direction`` is normalised on reading (CMU directions are unit to about 1e-6).

Reading AMC: when every frame has the first frame's layout (the usual case), a vectorised path
checks the layout with array operations and converts all numbers with one ``np.loadtxt`` call;
comments and blank lines in the body are stripped first. Anything else (bones reordered
between frames, leading blanks, errors) goes through a line-by-line reader that gives identical
values and the exact line of an error. Large files are processed in chunks of about 8 MB, so
memory stays proportional to the file size (a 200 MB AMC peaks at about 3x its size).

Units: lengths are multiplied by ``Skeleton.scale`` (metres per length unit; by default the CMU
convention ``0.0254 / units["length"]``). Angles are radians inside the library.
"""

from __future__ import annotations

import io
import itertools
import logging
import math
import os
import re
import stat
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ._io import atomic_open
from ._numbers import MAX_ABS_VALUE, parse_number
from .capture.fk import forward_kinematics as capture_fk
from .capture.mocap import Capture, FKResult, Rig
from .errors import AcclaimParseError
from .geometry.kinematics import chain_positions
from .geometry.rotations import euler_to_rotmats
from .limits import CMU_FPS, MAX_FRAMES, check_scale  # CMU_FPS re-exported

__all__ = [
    "CMU_FPS",
    "HUMAN_HEIGHT_RANGE",
    "Bone",
    "FKResult",
    "Motion",
    "Skeleton",
    "forward_kinematics",
    "read_amc",
    "read_asf",
    "rest_positions",
    "write_amc",
]

log = logging.getLogger(__name__)


#: rest heights (metres) outside this range get a logged warning
HUMAN_HEIGHT_RANGE = (1.0, 2.3)

_ROT_DOFS = ("rx", "ry", "rz")
_ASF_PUNCT = str.maketrans(",()", "   ")
_TRANS_DOFS = ("tx", "ty", "tz")
_ALL_DOFS = frozenset(("rx", "ry", "rz", "tx", "ty", "tz", "l"))


# --------------------------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False, eq=False)
class Bone:
    """One ASF bone.

    direction : (3,) float64 unit vector, rest pose, world axes.
    length : float, ASF length units (times ``Skeleton.scale`` for metres).
    axis : (3,) float64 radians, in ``axis_order`` order.
    dof : subset of ``rx ry rz tx ty tz l`` in file order (for the root: its channel ``order``).
    limits : one ``(lo, hi)`` per dof, may be +-inf; radians for rotational dofs, length units
        for the others. Empty for the root.
    """

    name: str
    id: int
    direction: NDArray[np.float64]
    length: float
    axis: NDArray[np.float64]
    axis_order: str = "XYZ"
    dof: tuple[str, ...] = ()
    limits: tuple[tuple[float, float], ...] = ()

    @property
    def C(self) -> NDArray[np.float64]:
        """(3, 3) the bone's axis rotation ``C_b`` (axis angles in ``axis_order``)."""
        return euler_to_rotmats(self.axis, self.axis_order)

    def __repr__(self) -> str:
        return f"Bone({self.name!r}, id={self.id}, length={self.length:g}, dof={' '.join(self.dof) or '-'})"


@dataclass(frozen=True, repr=False, eq=False)
class Skeleton:
    """An ASF skeleton. ``bones[0]`` is the root (name ``"root"``, length 0); parents come first.

    units : ``{"mass": float, "length": float, "angle": "deg" | "rad"}`` as in the file.
    root_order : the root's AMC channels, e.g. ``("TX", "TY", "TZ", "RX", "RY", "RZ")``.
    root_axis : the root's rotation order, e.g. ``"XYZ"``.
    root_position : (3,) length units. root_orientation : (3,) radians, in ``root_axis`` order.
    parents : (B,) int, -1 for the root.
    length_scale : metres per length unit if overridden (``read_asf(..., scale=)``), else None.
    """

    name: str
    path: str | None
    units: dict
    root_order: tuple[str, ...]
    root_axis: str
    root_position: NDArray[np.float64]
    root_orientation: NDArray[np.float64]
    bones: tuple[Bone, ...]
    parents: NDArray[np.int64]
    version: str = ""
    documentation: str = ""
    length_scale: float | None = None
    _index: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not self._index:
            self._index.update({b.name: i for i, b in enumerate(self.bones)})
        offs = np.cumsum([0] + [len(b.dof) for b in self.bones])
        object.__setattr__(
            self, "_slices", tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(offs))
        )

    @property
    def scale(self) -> float:
        """Metres per ASF length unit: the override, else the CMU convention 0.0254 / length."""
        if self.length_scale is not None:
            return float(self.length_scale)
        return 0.0254 / float(self.units.get("length", 1.0) or 1.0)

    @property
    def bone_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bones)

    @property
    def channel_slices(self) -> tuple[slice, ...]:
        """Columns of ``Motion.channels`` for each bone (the root has ``len(root_order)``)."""
        return self._slices  # type: ignore[attr-defined]

    @property
    def num_channels(self) -> int:
        return self._slices[-1].stop if self._slices else 0  # type: ignore[attr-defined]

    def bone_index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"skeleton {self.name!r} has no bone {name!r}") from None

    def bone(self, name: str) -> Bone:
        return self.bones[self.bone_index(name)]

    def rest_height(self, *, scale: float | None = None) -> float:
        """Height in metres of the rest pose: top minus bottom of all bone far ends (Y-up)."""
        p = rest_positions(self, scale=scale)
        return float(p[:, 1].max() - p[:, 1].min())

    def to_rig(self, *, scale: float | None = None, angle_unit: str | None = None) -> Rig:
        """The format-neutral tree (:class:`smplmocap.capture.mocap.Rig`), lengths in metres.

        Each bone is a joint at its start (its parent's far end), its segment the bone itself
        (``length * direction``), its axes ``C``, its direction the file's; the root's offset is
        its rest position. scale : metres per length unit (default :attr:`scale`).
        The rig is made once per scale and angle unit (skeletons are immutable).
        """
        s = self.scale if scale is None else float(scale)
        unit = self.units.get("angle", "deg") if angle_unit is None else angle_unit
        cache = self.__dict__.setdefault("_rigs", {})
        rig = cache.get((s, unit))
        if rig is not None:
            return rig
        vec = np.array([b.direction * b.length for b in self.bones]).reshape(-1, 3)
        segments = vec * s
        offsets = np.empty_like(segments)
        offsets[0] = self.root_position * s
        offsets[1:] = segments[self.parents[1:]]
        rig = Rig(
            names=self.bone_names,
            parents=self.parents,
            offsets=offsets,
            segments=segments,
            axes=np.array([b.C for b in self.bones]).reshape(-1, 3, 3),
            channels=tuple(b.dof for b in self.bones),
            angle_unit=unit,
            length_scale=s,
            directions=np.array([b.direction for b in self.bones], np.float64).reshape(-1, 3),
            name=self.name,
            path=self.path,
        )
        cache[(s, unit)] = rig
        return rig

    def __repr__(self) -> str:
        return (
            f"Skeleton({self.name!r}, bones={len(self.bones)}, channels={self.num_channels}, "
            f"scale={self.scale:.5g} m/unit, path={self.path!r})"
        )


@dataclass(frozen=True, repr=False, eq=False)
class Motion:
    """An AMC motion.

    frame_numbers : (F,) int64, as found in the file.
    channels : (F, C) float64, the values as in the file (degrees unless ``angle_unit == "rad"``;
        lengths in ASF units); columns ``skeleton.channel_slices[b]`` belong to bone ``b``.
    angle_unit : ``"deg"`` or ``"rad"``.
    fps : capture rate, frames per second (the file stores none: :data:`CMU_FPS` by default).
    """

    skeleton: Skeleton
    path: str | None
    frame_numbers: NDArray[np.int64]
    channels: NDArray[np.float64]
    angle_unit: str = "deg"
    fps: float = CMU_FPS

    def __post_init__(self) -> None:
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise ValueError(f"fps must be a positive number, got {self.fps}")
        object.__setattr__(self, "fps", float(self.fps))

    @property
    def num_frames(self) -> int:
        return int(self.channels.shape[0])

    def __len__(self) -> int:
        return self.num_frames

    def bone_values(self, name: str) -> NDArray[np.float64]:
        """(F, len(dof)) the channel values of one bone, as in the file."""
        return self.channels[:, self.skeleton.channel_slices[self.skeleton.bone_index(name)]]

    def crop(self, start: int = 0, stop: int | None = None, step: int = 1) -> Motion:
        """A motion holding frames ``[start:stop:step]`` (frame numbers kept)."""
        sl = slice(start, stop, step)
        return replace(
            self, frame_numbers=self.frame_numbers[sl].copy(), channels=self.channels[sl].copy()
        )

    def duration(self, fps: float | None = None) -> float:
        """Seconds covered at ``fps`` frames per second (default: the motion's own rate)."""
        return self.num_frames / float(self.fps if fps is None else fps)

    def with_fps(self, fps: float | None) -> Motion:
        """The same frames at capture rate ``fps`` (None: unchanged)."""
        return self if fps is None or float(fps) == self.fps else replace(self, fps=float(fps))

    def to_capture(self, *, scale: float | None = None, unit: str = "asf") -> Capture:
        """The format-neutral motion (:class:`smplmocap.capture.mocap.Capture`) every stage reads: the
        skeleton's rig, these channels, the capture rate and frame numbers, and what an ASF
        says about itself (its rest is the T-pose, each bone's ``axis`` names its hinge, Y up);
        ``source`` is this motion. ``mocap.forward_kinematics`` of it gives what
        :func:`forward_kinematics` gives (far ends = segment ends)."""
        rig = self.skeleton.to_rig(scale=scale, angle_unit=self.angle_unit)
        return Capture(
            rig, self.channels, self.fps, path=self.path, frame_numbers=self.frame_numbers,
            rest_is_t_pose=True, joint_axes=True, smpl_names=False, up="+y", unit=unit,
            source=self,
        )  # fmt: skip

    def __repr__(self) -> str:
        return (
            f"Motion({self.skeleton.name!r}, frames={self.num_frames}, channels={self.channels.shape[1]}, "
            f"fps={self.fps:g}, angle_unit={self.angle_unit!r}, path={self.path!r})"
        )


# --------------------------------------------------------------------------------------------
# Input helpers
# --------------------------------------------------------------------------------------------


def _load_bytes(path_or_text: str | os.PathLike[str] | bytes) -> tuple[bytes, str | None]:
    """(raw bytes, path or None). A str containing a newline is text; otherwise a path."""
    if isinstance(path_or_text, bytes):
        return _strip_bom(path_or_text), None
    if isinstance(path_or_text, str) and ("\n" in path_or_text or "\r" in path_or_text):
        return _strip_bom(path_or_text.lstrip("\ufeff").encode("utf-8")), None
    p = Path(path_or_text)
    if p.is_dir():
        raise IsADirectoryError(f"{p}: is a directory, expected an ASF/AMC file")
    data = _read_regular(p)
    return _strip_bom(data), str(p)


#: the largest ASF or AMC file read (the longest CMU trial is about 8 MB of text)
MAX_FILE_BYTES = 1 << 30


def _read_regular(p: Path) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_FILE_BYTES` (a device such as
    ``/dev/zero`` or a FIFO would be read without end)."""
    with open(p, "rb") as fh:  # FileNotFoundError propagates with the path in it
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise AcclaimParseError("not a regular file (a device, FIFO or socket)", path=str(p))
        if st.st_size > MAX_FILE_BYTES:
            raise AcclaimParseError(
                f"file holds {st.st_size:,} bytes, more than the {MAX_FILE_BYTES:,} read",
                path=str(p),
            )
        return fh.read()  # (read(n) would allocate n bytes at once)


def _strip_bom(data: bytes) -> bytes:
    """Drop a UTF-8 byte order mark (some Windows editors write one)."""
    return data[3:] if data.startswith(b"\xef\xbb\xbf") else data


def _check_bytes(data: bytes, path: str | None, kind: str) -> str:
    """Reject empty and binary input; return the encoding to use ("utf-8", else "latin-1")."""
    if not data or data.isspace():
        raise AcclaimParseError(f"empty file, expected an {kind} file", path=path, line=1)
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        raise AcclaimParseError(
            f"binary data (NUL byte), expected an {kind} text file", path=path, line=line
        )
    if data.isascii():
        return "utf-8"
    try:
        data.decode("utf-8")
        return "utf-8"
    except UnicodeDecodeError:
        log.debug("%s: not UTF-8, reading as Latin-1", path or "<text>")
        return "latin-1"


def _decode(data: bytes, path: str | None, kind: str) -> str:
    return data.decode(_check_bytes(data, path, kind))


def _strip_comment(line: str) -> str:
    i = line.find("#")
    if i >= 0:
        line = line[:i]
    return line.strip()


#: the most digits a frame number may have (frame numbers are stored as int64)
_MAX_FRAME_DIGITS = 15


def _float(
    tok: str, path: str | None, line: int, what: str, *, allow_inf: bool = False
) -> float:
    """A number as written in an Acclaim file (:func:`~smplmocap._numbers.parse_number`: ASCII,
    finite, at most :data:`MAX_ABS_VALUE`; ``allow_inf``: +-inf too, as ``limits`` may be)."""
    try:
        return parse_number(tok, allow_inf=allow_inf)
    except ValueError as exc:
        raise AcclaimParseError(f"{what}: {exc}", path=path, line=line) from None


def _floats(
    toks: Sequence[str], n: int, path: str | None, line: int, what: str
) -> NDArray[np.float64]:
    if len(toks) != n:
        raise AcclaimParseError(
            f"{what}: expected {n} numbers, found {len(toks)}", path=path, line=line
        )
    return np.array([_float(t, path, line, what) for t in toks], dtype=np.float64)


def _axis_order(tok: str, path: str | None, line: int) -> str:
    order = tok.upper()
    if not order or any(c not in "XYZ" for c in order) or len(set(order)) != len(order):
        raise AcclaimParseError(
            f"axis order {tok!r}: expected letters from XYZ such as 'XYZ'", path=path, line=line
        )
    return order


# --------------------------------------------------------------------------------------------
# ASF
# --------------------------------------------------------------------------------------------


#: the sections read_asf knows; others are logged and skipped
_ASF_SECTIONS = ("version", "name", "units", "documentation", "root", "bonedata", "hierarchy")

#: an ASF section's content lines: (1-based line number, the line without comment or padding)
_Entries = list[tuple[int, str]]


def read_asf(
    path_or_text: str | os.PathLike[str] | bytes, *, scale: float | None = None
) -> Skeleton:
    """Read an ASF skeleton from a path, or from the file's text (a str with newlines, or bytes).

    scale : metres per length unit, overriding the CMU convention ``0.0254 / units.length``.
    Logs a warning when the rest height falls outside :data:`HUMAN_HEIGHT_RANGE`.
    Raises :class:`AcclaimParseError` naming the file and line on malformed input.

    The grammar is read section by section, each in one function, in file-check order: the
    sections (:func:`_asf_sections`), ``:units`` (:func:`_asf_units`), ``:root``
    (:func:`_asf_root`), ``:bonedata`` (:func:`_asf_bonedata`, one bone: :func:`_parse_bone`),
    ``:hierarchy`` (:func:`_asf_hierarchy`), then the bones parents first
    (:func:`_parent_first`).
    """
    if scale is not None:
        check_scale(float(scale))  # ValueError: a library caller's mistake
    data, path = _load_bytes(path_or_text)
    text = _decode(data, path, "ASF")
    lines = [line for _, line in _iter_lines(text)]
    sections, section_line = _asf_sections(lines, path)

    version = " ".join(s for _, s in sections.get("version", []))
    name = " ".join(s for _, s in sections.get("name", [])) or "unnamed"
    documentation = "\n".join(s for _, s in sections.get("documentation", []))
    units = _asf_units(sections.get("units", []), path, scale)
    to_rad = (math.pi / 180.0) if units["angle"] == "deg" else 1.0
    root_order, root_axis, root_position, root_orientation = _asf_root(
        sections["root"], path, to_rad, section_line["root"]
    )
    root = Bone(
        name="root",
        id=0,
        direction=np.zeros(3),
        length=0.0,
        axis=root_orientation[["XYZ".index(c) for c in root_axis]],
        axis_order=root_axis,
        dof=tuple(t.lower() for t in root_order),
        limits=(),
    )
    bones, bone_line = _asf_bonedata(sections["bonedata"], path, to_rad, root, section_line["root"])
    parent_of = _asf_hierarchy(sections["hierarchy"], bones, bone_line, path)
    ordered, parents = _parent_first(bones, parent_of)

    skel = Skeleton(
        name=name,
        path=path,
        units=units,
        root_order=root_order,
        root_axis=root_axis,
        root_position=root_position,
        root_orientation=root_orientation,
        bones=tuple(ordered),
        parents=parents,
        version=version,
        documentation=documentation,
        length_scale=None if scale is None else float(scale),
    )
    _check_height(skel)
    return skel


def _asf_sections(lines: list[str], path: str | None) -> tuple[dict[str, _Entries], dict[str, int]]:
    """The ASF's lines split into sections: (section name -> its content lines, section name ->
    the line of its keyword).

    Comments and blank lines go; outside ``:documentation``, ASF 1.10's commas and parentheses
    are whitespace. Text after a keyword (``:name VICON``) is the section's first line. Raises
    on a line before any section, a section given twice (``:documentation`` may repeat), and a
    missing ``:root``, ``:bonedata`` or ``:hierarchy`` (on the last line); unknown sections
    are logged and kept.
    """
    sections: dict[str, _Entries] = {}
    section_line: dict[str, int] = {}
    current: _Entries | None = None
    doc_lines: _Entries | None = None
    for i, raw in enumerate(lines, start=1):
        s = _strip_comment(raw)
        if not s:
            continue
        if current is not doc_lines:
            s = s.translate(_ASF_PUNCT).strip()  # ASF 1.10: commas and parentheses are whitespace
            if not s:
                continue
        if s.startswith(":"):
            head, _, rest = s[1:].partition(" ")
            key = head.strip().lower()
            if key in sections and key != "documentation":
                raise AcclaimParseError(f"section :{key} appears twice", path=path, line=i)
            current = sections.setdefault(key, [])
            doc_lines = sections["documentation"] if key == "documentation" else None
            section_line.setdefault(key, i)
            rest = rest.strip()
            if rest:
                current.append((i, rest))
            continue
        if current is None:
            raise AcclaimParseError(
                f"expected a ':' section keyword, found {s[:40]!r}", path=path, line=i
            )
        current.append((i, s))

    end_line = len(lines)
    for key in ("root", "bonedata", "hierarchy"):
        if key not in sections:
            raise AcclaimParseError(
                f"no :{key} section (is this an ASF file?)", path=path, line=end_line
            )
    for key in sections:
        if key not in _ASF_SECTIONS:
            log.debug("%s: ignoring section :%s", path or "<text>", key)
    return sections, section_line


def _asf_units(entries: _Entries, path: str | None, scale: float | None) -> dict:
    """The ``:units`` section: ``mass`` and ``length`` (numbers; a length must be positive and,
    unless ``scale`` is given, give a scale ``0.0254 / length`` inside the limits), ``angle``
    (``deg`` or ``rad``), any other key kept as text. Defaults: 1, 1, ``"deg"``."""
    units: dict = {"mass": 1.0, "length": 1.0, "angle": "deg"}
    for ln, s in entries:
        toks = s.split()
        key = toks[0].lower()
        if len(toks) < 2:
            raise AcclaimParseError(f"units: {key} has no value", path=path, line=ln)
        if key == "angle":
            v = toks[1].lower()
            if v.startswith("deg"):
                units["angle"] = "deg"
            elif v.startswith("rad"):
                units["angle"] = "rad"
            else:
                raise AcclaimParseError(
                    f"units: angle {toks[1]!r}, expected 'deg' or 'rad'", path=path, line=ln
                )
        elif key in ("mass", "length"):
            units[key] = _float(toks[1], path, ln, f"units {key}")
            if key == "length" and not units[key] > 0:
                raise AcclaimParseError(
                    f"units: length {toks[1]} must be positive", path=path, line=ln
                )
            if key == "length" and scale is None:
                try:
                    check_scale(0.0254 / units[key])
                except ValueError as exc:
                    raise AcclaimParseError(
                        f"units: length {toks[1]} gives {exc}", path=path, line=ln
                    ) from None
        else:
            units[key] = " ".join(toks[1:])
    return units


def _asf_root(
    entries: _Entries, path: str | None, to_rad: float, root_line: int
) -> tuple[tuple[str, ...], str, NDArray[np.float64], NDArray[np.float64]]:
    """The ``:root`` section: (channel order such as ``("TX", ..., "RZ")``, axis order,
    position (3,) in length units, orientation (3,) radians about X, Y, Z).

    ``order`` takes distinct channels among TX TY TZ RX RY RZ, ``axis`` one order of all three
    axes (checked on ``root_line``, the section's keyword, when the section is done); other
    keywords are logged and skipped.
    """
    root_order: tuple[str, ...] = ("TX", "TY", "TZ", "RX", "RY", "RZ")
    root_axis = "XYZ"
    root_position = np.zeros(3)
    root_orientation = np.zeros(3)
    for ln, s in entries:
        toks = s.split()
        key = toks[0].lower()
        if key == "order":
            root_order = tuple(t.upper() for t in toks[1:])
            bad = [t for t in root_order if t.lower() not in _ALL_DOFS]
            if bad or len(set(root_order)) != len(root_order):
                raise AcclaimParseError(
                    f"root order {' '.join(toks[1:])!r}: expected distinct channels among TX TY TZ RX RY RZ",
                    path=path,
                    line=ln,
                )
        elif key == "axis":
            if len(toks) != 2:
                raise AcclaimParseError(
                    "root axis: expected one order such as XYZ", path=path, line=ln
                )
            root_axis = _axis_order(toks[1], path, ln)
        elif key == "position":
            root_position = _floats(toks[1:], 3, path, ln, "root position")
        elif key == "orientation":
            root_orientation = _floats(toks[1:], 3, path, ln, "root orientation") * to_rad
        else:
            log.debug("%s:%d: ignoring root keyword %r", path or "<text>", ln, key)
    if len(root_axis) != 3:
        raise AcclaimParseError(
            f"root axis {root_axis!r}: expected three axes", path=path, line=root_line
        )
    return root_order, root_axis, root_position, root_orientation


def _asf_bonedata(
    entries: _Entries, path: str | None, to_rad: float, root: Bone, root_line: int
) -> tuple[list[Bone], dict[str, int]]:
    """The ``:bonedata`` section: ([root, bones in file order], bone name -> the line of its
    ``begin``; the root's is ``root_line``). Each ``begin`` ... ``end`` block is one bone
    (:func:`_parse_bone`); a bone's name is used once."""
    bones: list[Bone] = [root]
    bone_line: dict[str, int] = {"root": root_line}
    block: _Entries | None = None
    for ln, s in entries:
        low = s.lower()
        if low == "begin":
            if block is not None:
                raise AcclaimParseError(
                    "'begin' inside a bone block: expected 'end' first", path=path, line=ln
                )
            block = [(ln, s)]
        elif low == "end":
            if block is None:
                raise AcclaimParseError("'end' without 'begin' in :bonedata", path=path, line=ln)
            bone = _parse_bone(block, path, to_rad)
            if bone.name in bone_line:
                raise AcclaimParseError(
                    f"bone {bone.name!r} defined twice", path=path, line=block[0][0]
                )
            bone_line[bone.name] = block[0][0]
            bones.append(bone)
            block = None
        else:
            if block is None:
                raise AcclaimParseError(
                    f"expected 'begin' in :bonedata, found {s[:40]!r}", path=path, line=ln
                )
            block.append((ln, s))
    if block is not None:
        raise AcclaimParseError(
            "bone block not closed: expected 'end'", path=path, line=block[-1][0]
        )
    return bones, bone_line


def _asf_hierarchy(
    entries: _Entries, bones: list[Bone], bone_line: dict[str, int], path: str | None
) -> dict[str, str]:
    """The ``:hierarchy`` section: bone name -> its parent's name, for every bone but the root.

    Each line is ``parent child ...``. Raises on an unknown bone, a second parent, a cycle, and
    a bone not connected to the root (on the line of its ``begin``, from ``bone_line``).

    Linear in the number of bones (a chain of 100,000 bones is read at once): each bone's tree
    is tracked with a union-find whose representative knows the tree's top, so a link
    "par child" closes a cycle exactly when `child` (which has no parent yet) is the top of the
    tree `par` is in.
    """
    by_name = {b.name: b for b in bones}
    parent_of: dict[str, str] = {}
    group: dict[str, str] = {b.name: b.name for b in bones}  # union-find parent
    top: dict[str, str] = {b.name: b.name for b in bones}  # representative -> top of its tree

    def find(x: str) -> str:
        r = x
        while group[r] != r:
            r = group[r]
        while group[x] != r:  # path compression
            group[x], x = r, group[x]
        return r

    state = "before"
    for ln, s in entries:
        toks = s.split()
        low = toks[0].lower()
        if low == "begin" and len(toks) == 1:
            state = "in"
            continue
        if low == "end" and len(toks) == 1:
            state = "after"
            continue
        if state != "in":
            log.debug("%s:%d: hierarchy line outside begin/end", path or "<text>", ln)
        for t in toks:
            if t not in by_name:
                raise AcclaimParseError(f"hierarchy names unknown bone {t!r}", path=path, line=ln)
        par = toks[0]
        for child in toks[1:]:
            if child == "root":
                raise AcclaimParseError(
                    "hierarchy makes the root a child (cycle)", path=path, line=ln
                )
            if child in parent_of:
                raise AcclaimParseError(
                    f"bone {child!r} already has parent {parent_of[child]!r}", path=path, line=ln
                )
            if child == par:
                raise AcclaimParseError(
                    f"bone {child!r} is its own parent (cycle)", path=path, line=ln
                )
            rp = find(par)
            if top[rp] == child:  # child is an ancestor of par
                raise AcclaimParseError(
                    f"hierarchy has a cycle through {child!r} and {par!r}", path=path, line=ln
                )
            parent_of[child] = par
            group[find(child)] = rp  # child's tree hangs below par: its top is par's top
    for b in bones[1:]:
        if top[find(b.name)] != "root":
            raise AcclaimParseError(
                f"bone {b.name!r} is not connected to the root in :hierarchy",
                path=path,
                line=bone_line[b.name],
            )
    return parent_of


def _parent_first(
    bones: list[Bone], parent_of: dict[str, str]
) -> tuple[list[Bone], NDArray[np.int64]]:
    """(bones parents first, keeping file order where possible; (B,) int64 parent indices into
    that order, -1 for the root). ``bones[0]`` is the root.

    This is the order of repeated passes over the bones in file order, each placing the bones
    whose parent is placed: a bone is placed in its parent's pass when it comes later in the
    file than its parent, else in the next pass (children of the root: pass 1). Sorting by
    (pass, file position) gives it in linear time (passes are computed parents first, walking
    the tree from the root).
    """
    root = bones[0]
    file_pos = {b.name: i for i, b in enumerate(bones)}
    children: dict[str, list[str]] = {b.name: [] for b in bones}
    for b in bones[1:]:
        children[parent_of[b.name]].append(b.name)
    passes: dict[str, int] = {"root": 0}
    stack = ["root"]
    while stack:
        par = stack.pop()
        for child in children[par]:
            same = par != "root" and file_pos[par] < file_pos[child]
            passes[child] = passes[par] if same else passes[par] + 1
            stack.append(child)
    ordered = [root, *sorted(bones[1:], key=lambda b: (passes[b.name], file_pos[b.name]))]
    placed = {b.name: i for i, b in enumerate(ordered)}
    parents = np.array([-1] + [placed[parent_of[b.name]] for b in ordered[1:]], dtype=np.int64)
    return ordered, parents


_BONE_KEYS = ("id", "name", "direction", "length", "axis", "dof", "limits")


def _parse_bone(block: list[tuple[int, str]], path: str | None, to_rad: float) -> Bone:
    """One begin..end block -> Bone. Keys may span lines (limits do)."""
    fields: dict[str, list[tuple[int, str]]] = {}
    key_line: dict[str, int] = {}
    cur: list[tuple[int, str]] | None = None
    for ln, s in block[1:]:
        toks = s.split()
        k = toks[0].lower()
        if k in _BONE_KEYS or k in ("bodymass", "cofmass"):
            cur = fields.setdefault(k, [])
            key_line[k] = ln
            cur.extend((ln, t) for t in toks[1:])
        elif cur is not None and key_line.get("limits") is not None and cur is fields.get("limits"):
            cur.extend((ln, t) for t in toks)  # limits continue on the following lines
        else:
            # unknown keyword: ignore its line
            log.debug("%s:%d: ignoring bone keyword %r", path or "<text>", ln, k)
            cur = None
    start = block[0][0]
    for k in ("name", "direction", "length"):
        if k not in fields:
            raise AcclaimParseError(f"bone block has no '{k}'", path=path, line=start)

    def one(k: str) -> tuple[int, str]:
        vals = fields[k]
        if len(vals) != 1:
            raise AcclaimParseError(
                f"bone '{k}': expected one value, found {len(vals)}", path=path, line=key_line[k]
            )
        return vals[0]

    ln, name = one("name")
    bone_id = 0
    if "id" in fields:
        ln, t = one("id")
        v = _float(t, path, ln, "bone id")
        if v != int(v):
            raise AcclaimParseError(f"bone id {t!r} is not an integer", path=path, line=ln)
        bone_id = int(v)
    ln = key_line["direction"]
    direction = _floats(
        [t for _, t in fields["direction"]], 3, path, ln, f"bone {name!r} direction"
    )
    ln, t = one("length")
    length = _float(t, path, ln, f"bone {name!r} length")
    if not (length >= 0 and math.isfinite(length)):
        raise AcclaimParseError(
            f"bone {name!r} length {t} must be finite and >= 0", path=path, line=ln
        )
    norm = float(np.linalg.norm(direction))
    if not math.isfinite(norm):
        raise AcclaimParseError(
            f"bone {name!r} direction is not finite", path=path, line=key_line["direction"]
        )
    if norm > 0:
        direction = direction / norm
    elif length > 0:
        raise AcclaimParseError(
            f"bone {name!r} has a zero direction but length {length:g}",
            path=path,
            line=key_line["direction"],
        )
    axis = np.zeros(3)
    axis_order = "XYZ"
    if "axis" in fields:
        toks = [t for _, t in fields["axis"]]
        ln = key_line["axis"]
        if len(toks) != 4:
            raise AcclaimParseError(
                f"bone {name!r} axis: expected 3 angles and an order such as XYZ",
                path=path,
                line=ln,
            )
        xyz = _floats(toks[:3], 3, path, ln, f"bone {name!r} axis") * to_rad  # about X, Y, Z
        axis_order = _axis_order(toks[3], path, ln)
        if len(axis_order) != 3:
            raise AcclaimParseError(
                f"bone {name!r} axis order {toks[3]!r}: expected three axes", path=path, line=ln
            )
        axis = xyz[["XYZ".index(c) for c in axis_order]]  # in axis_order order
    dof: tuple[str, ...] = ()
    if "dof" in fields:
        dof = tuple(t.lower() for _, t in fields["dof"])
        ln = key_line["dof"]
        bad = [d for d in dof if d not in _ALL_DOFS]
        if bad:
            raise AcclaimParseError(
                f"bone {name!r} dof {bad[0]!r}: expected rx ry rz tx ty tz l", path=path, line=ln
            )
        if len(set(dof)) != len(dof):
            raise AcclaimParseError(f"bone {name!r} repeats a dof", path=path, line=ln)
    limits: tuple[tuple[float, float], ...] = ()
    if "limits" in fields:
        raw = [t for _, t in fields["limits"]]
        ln = key_line["limits"]
        if len(raw) != 2 * len(dof):
            raise AcclaimParseError(
                f"bone {name!r} limits: expected {len(dof)} (lo hi) pairs for dof {' '.join(dof)}, "
                f"found {len(raw)} numbers",
                path=path,
                line=ln,
            )
        vals = [_float(t, path, ln, f"bone {name!r} limits", allow_inf=True) for t in raw]
        lim = []
        for j, d in enumerate(dof):
            f = to_rad if d in _ROT_DOFS else 1.0
            lim.append((vals[2 * j] * f, vals[2 * j + 1] * f))
        limits = tuple(lim)
    return Bone(
        name=name,
        id=bone_id,
        direction=direction,
        length=length,
        axis=axis,
        axis_order=axis_order,
        dof=dof,
        limits=limits,
    )


def _check_height(skel: Skeleton, scale: float | None = None) -> None:
    """Log a warning (once per skeleton and scale) if the rest height is not a human's."""
    s = skel.scale if scale is None else float(scale)
    checked = skel.__dict__.setdefault("_heights_checked", set())
    if s in checked:
        return
    checked.add(s)
    h = skel.rest_height(scale=s)
    lo, hi = HUMAN_HEIGHT_RANGE
    if not (lo <= h <= hi):
        given = scale is not None or skel.length_scale is not None
        log.warning(
            "%s: rest height is %.3f m at %.5g m per length unit, outside the human range %.1f-%.1f m; "
            + ("check the scale given (CLI: --scale, metres per file unit)" if given else
               "pass scale= (CLI: --scale) if the length unit is not CMU's"),
            skel.path or skel.name,
            h,
            skel.scale if scale is None else scale,
            lo,
            hi,
        )  # fmt: skip


# --------------------------------------------------------------------------------------------
# AMC
# --------------------------------------------------------------------------------------------

_CHUNK_BYTES = 8 << 20  # fast path works on pieces of about this size (bounded extra memory)
_COMMENT = re.compile(rb"#[^\n]*")
_BLANK_LINES = re.compile(rb"\n\s*\n")  # one or more blank lines (and the newline before)
_FRAME_LINE = re.compile(rb"\n[ \t]*\d+[ \t\r]*(?=\n)")


def read_amc(
    path_or_text: str | os.PathLike[str] | bytes,
    skeleton: Skeleton,
    *,
    allow_truncated: bool = False,
    fps: float = CMU_FPS,
) -> Motion:
    """Read an AMC motion for ``skeleton`` from a path, or from the file's text.

    fps : the capture rate (AMC files do not store one; CMU captured at 120).

    Every frame must list each bone that has dofs exactly once (any order), with as many values
    as the bone has dofs; bones without dofs may be left out (or listed with no values).
    A file that ends in the middle of a frame raises, unless ``allow_truncated`` is true: then the
    incomplete last frame is dropped with a logged warning.

    Raises :class:`AcclaimParseError` naming the file and the line.
    """
    data, path = _load_bytes(path_or_text)
    encoding = _check_bytes(data, path, "AMC")
    if b"\n" not in data:  # old Mac files end lines with CR only
        data = data.replace(b"\r", b"\n")
    # header: ':' keywords, '#' comments, blank lines, up to the first frame number
    angle_unit = skeleton.units.get("angle", "deg")
    all_3dof = False  # :FORCE-ALL-JOINTS-BE-3DOF: every bone line holds rx ry rz
    pos = 0
    lineno = 0
    n = len(data)
    body_start = None
    while pos < n:
        end = data.find(b"\n", pos)
        if end < 0:
            end = n
        lineno += 1
        s = data[pos:end].split(b"#", 1)[0].strip()
        if s:
            if s.startswith(b":"):
                kw = s[1:].decode(encoding).strip().lower()
                if kw.startswith("rad"):
                    angle_unit = "rad"
                elif kw.startswith("deg"):
                    angle_unit = "deg"
                elif kw.startswith("force-all-joints-be-3dof"):
                    all_3dof = True
                # :FULLY-SPECIFIED and others carry no information we need
            elif s.isdigit():
                body_start = pos
                break
            else:
                raise AcclaimParseError(
                    f"expected a frame number or a ':' keyword before the first frame, found "
                    f"{s[:40].decode(encoding, 'replace')!r} (is this an AMC file?)",
                    path=path,
                    line=lineno,
                )
        pos = end + 1
    if body_start is None:
        raise AcclaimParseError(
            "no frames found (expected a frame number line)", path=path, line=max(lineno, 1)
        )
    result = None if all_3dof else _amc_fast(data, body_start, skeleton, encoding, path)
    if result is None and not all_3dof and (
        data.find(b"#", body_start) >= 0 or _BLANK_LINES.search(data, body_start)
    ):
        # comments or blank lines in the body: try again without them (line numbers are only
        # needed for errors, and those come from the line-by-line reader below)
        body = _COMMENT.sub(b"", data[body_start:])
        body = _BLANK_LINES.sub(b"\n", body)
        result = _amc_fast(body.lstrip(), 0, skeleton, encoding, path)
    if result is None:
        text = data.decode(encoding)
        frame_numbers, channels = _amc_slow(
            text, skeleton, path, allow_truncated=allow_truncated, all_3dof=all_3dof
        )
    else:
        frame_numbers, channels = result
    return Motion(
        skeleton=skeleton,
        path=path,
        frame_numbers=frame_numbers,
        channels=channels,
        angle_unit=angle_unit,
        fps=fps,
    )


def _amc_fast(data: bytes, start: int, skeleton: Skeleton, encoding: str, path: str | None = None):
    """Vectorised parse when every frame has the first frame's layout; None to use the slow path.

    Learns the layout (bone lines in order, values per line) from the first frame. For each chunk
    of frames it then checks with array operations that every frame has exactly that layout
    (lines per frame, each line starting with the expected bone name, tokens per line, frame
    lines holding only digits), joins each frame into one row and converts all values with one
    ``np.loadtxt`` call (C parser, correctly rounded like ``float``). Any deviation (comments,
    blank lines, leading blanks, another bone order, wrong counts, non-numbers) returns None and
    the caller uses the line-by-line path, which also finds the exact line of an error.
    """
    if data.find(b"#", start) >= 0:
        return None
    if not data[start : start + 1].isdigit():
        return None
    # layout from the first frame
    layout: list[int] = []  # bone index per bone line
    counts: list[int] = []
    pos = data.find(b"\n", start)
    if pos < 0:
        return None
    pos += 1
    n = len(data)
    while pos < n:
        end = data.find(b"\n", pos)
        if end < 0:
            end = n
        toks = data[pos:end].split()
        if not toks:
            return None
        if toks[0].isdigit() and len(toks) == 1:
            break
        try:
            b = skeleton.bone_index(toks[0].decode(encoding))
        except KeyError:
            return None
        layout.append(b)
        counts.append(len(toks) - 1)
        pos = end + 1
    slices = skeleton.channel_slices
    needed = {i for i, bo in enumerate(skeleton.bones) if bo.dof}
    if len(set(layout)) != len(layout) or not needed.issubset(layout):
        return None
    for b, c in zip(layout, counts):
        if c != len(skeleton.bones[b].dof):
            return None
    names = [skeleton.bones[b].name.encode(encoding) for b in layout]
    lines_per_frame = 1 + len(layout)
    value_cols: list[int] = []
    chan_cols: list[int] = []
    j = 1
    for b, c in zip(layout, counts):
        value_cols.extend(range(j + 1, j + 1 + c))
        chan_cols.extend(range(slices[b].start, slices[b].stop))
        j += 1 + c
    chan_idx = np.asarray(chan_cols, dtype=np.intp)

    # frame number, then the value columns in skeleton channel order (loadtxt returns columns in
    # usecols order, so no reordering afterwards)
    by_channel = np.empty(len(chan_idx), dtype=np.int64)
    by_channel[chan_idx] = value_cols
    usecols = [0, *by_channel.tolist()]
    L = lines_per_frame
    tokens_per_frame = 1 + sum(1 + c for c in counts)
    # every bone line starts with its name then a blank. The names are compared 8 bytes at a time
    # as little-endian uint64 words read at each line start: word k of name j covers its bytes
    # 8k .. 8k+7, masked to the name's length.
    name_lens = np.array([len(nm) for nm in names], dtype=np.int64)  # (nb,)
    n_words = max(1, -(-int(name_lens.max()) // 8))
    words = np.zeros((n_words, len(names)), dtype=np.uint64)  # expected, (words, nb)
    masks = np.zeros((n_words, len(names)), dtype=np.uint64)
    for j, nm in enumerate(names):
        padded = nm.ljust(8 * n_words, b"\0")
        for k in range(n_words):
            chunk = padded[8 * k : 8 * k + 8]
            used = max(0, min(8, len(nm) - 8 * k))
            words[k, j] = int.from_bytes(chunk, "little")
            masks[k, j] = (1 << (8 * used)) - 1
    pad = 8 * n_words + 8

    fnums: list[NDArray[np.int64]] = []
    chans: list[NDArray[np.float64]] = []
    total = 0
    a = start
    while a < n:
        b_ = min(a + _CHUNK_BYTES, n)
        if b_ < n:
            m = _FRAME_LINE.search(data, b_ - 1)
            b_ = n if m is None else m.start() + 1
        k = b_
        while k > a and data[k - 1] in b" \t\r\n\x0b\x0c":  # trailing blanks
            k -= 1
        piece = data[a:k]
        a = b_
        if not piece:
            continue
        piece += b"\n" + bytes(pad)  # the padding keeps word reads inside the buffer
        word_view = np.ndarray(  # word_view[i] = bytes i .. i+7 as a little-endian uint64
            shape=(len(piece) - 7,), dtype="<u8", buffer=piece, strides=(1,)
        )
        padded_buf = np.frombuffer(piece, dtype=np.uint8)
        buf = padded_buf[: len(piece) - pad]
        nl = np.flatnonzero(buf == 10)  # (F * L,) line ends
        if len(nl) % L:
            return None
        nf = len(nl) // L
        starts = np.empty(len(nl), dtype=np.int64)  # line starts
        starts[0] = 0
        starts[1:] = nl[:-1] + 1
        # each bone line starts with its name followed by a blank
        bone_starts = starts.reshape(nf, L)[:, 1:]  # (F, nb)
        if not (padded_buf[bone_starts + name_lens] <= 32).all():  # the blank after each name
            return None
        for k in range(n_words):
            got = word_view[bone_starts + 8 * k]  # (F, nb) uint64, unaligned reads
            if not ((got & masks[k]) == words[k]).all():
                return None
        # total token count as in the layout. loadtxt below raises on a row lacking a value
        # column, so no row is short; with the total right, no row is long either. With the
        # names in place and every other column a number, this fixes the count of every line.
        blank = buf <= 32
        n_tokens = int(np.count_nonzero(np.greater(blank[:-1], blank[1:]))) + int(not blank[0])
        if n_tokens != nf * tokens_per_frame:
            return None
        # frame-number lines: digits, then blanks only
        fs, fe = starts[0::L], nl[0::L]
        width = int((fe - fs).max())
        g = buf[np.minimum(fs[:, None] + np.arange(width), len(buf) - 1)]  # (F, width)
        inside = np.arange(width) < (fe - fs)[:, None]
        digit = (g >= 48) & (g <= 57)
        if not (digit[:, 0].all() and (digit | (g <= 32) | ~inside).all()):
            return None
        # one row per frame: line ends inside a frame become blanks
        rows = buf.copy()
        rows[nl] = 32
        rows[nl[L - 1 :: L]] = 10
        if piece.find(b"\r") >= 0:  # CRLF: np.loadtxt would take a CR for a line end
            rows[rows == 13] = 32
        try:
            vals = np.loadtxt(  # type: ignore[call-overload]
                io.BytesIO(rows.data), usecols=usecols, comments=None, ndmin=2, dtype=np.float64
            )
        except ValueError:
            return None
        if vals.shape != (nf, len(usecols)):
            return None
        fn = vals[:, 0]
        if not (fn == np.floor(fn)).all() or (fn >= 10.0**_MAX_FRAME_DIGITS).any():
            return None
        if not (np.abs(vals[:, 1:]) <= MAX_ABS_VALUE).all():  # NaN, inf, huge: the slow path says where
            return None
        if len(fn) > 1 and not (fn[1:] > fn[:-1]).all():
            return None
        if fnums and not fn[0] > fnums[-1][-1]:
            return None
        ch = np.ascontiguousarray(vals[:, 1:])  # (F, C) in skeleton channel order
        fnums.append(fn.astype(np.int64))
        chans.append(ch)
        total += nf
        if total > MAX_FRAMES:
            raise AcclaimParseError(f"more than the {MAX_FRAMES:,} frames allowed", path=path)
    if not chans:
        return None
    if len(chans) == 1:
        return fnums[0], chans[0]
    return np.concatenate(fnums), np.concatenate(chans, axis=0)


def _iter_lines(text: str) -> Iterator[tuple[int, str]]:
    """(1-based line number, line) lazily, for LF, CRLF or (old Mac) CR-only endings.

    Only ``\n`` (or ``\r`` when the text has no ``\n``) ends a line, so line numbers match what
    editors show even for Latin-1 text holding other control characters.
    """
    sep = "\n" if "\n" in text or "\r" not in text else "\r"
    pos = 0
    n = len(text)
    ln = 0
    while pos < n:
        end = text.find(sep, pos)
        if end < 0:
            end = n
        ln += 1
        yield ln, text[pos:end].rstrip("\r")
        pos = end + 1


def _amc_slow(
    text: str, skeleton: Skeleton, path: str | None, *, allow_truncated: bool, all_3dof: bool = False
):
    """Line-by-line parse of any valid AMC; exact line numbers in errors.

    all_3dof : the file has ``:FORCE-ALL-JOINTS-BE-3DOF``: a bone line other than the root's may
    carry three values, the angles about X, Y and Z whatever the bone's ``dof`` (the values of
    the bone's rotational dofs are taken from them; a bone with translation or length dofs must
    then list its dofs as usual).
    """
    bones = skeleton.bones
    slices = skeleton.channel_slices
    index = {b.name: i for i, b in enumerate(bones)}
    ndof = [len(b.dof) for b in bones]
    needed = [i for i, b in enumerate(bones) if b.dof]
    nch = skeleton.num_channels

    fnums: list[int] = []
    rows: list[NDArray[np.float64]] = []
    row: NDArray[np.float64] | None = None
    seen: set[int] = set()
    frame_line = 0
    last_line = 0
    in_header = True

    def finish(at_eof: bool) -> bool:
        missing = [bones[i].name for i in needed if i not in seen]
        if missing:
            if at_eof and allow_truncated:
                log.warning(
                    "%s:%d: file ends in the middle of frame %d (missing %s); dropped that frame",
                    path or "<text>",
                    last_line,
                    fnums[-1],
                    ", ".join(missing[:5]),
                )
                fnums.pop()
                return False
            where = last_line if at_eof else frame_line
            what = "file ends in the middle of frame" if at_eof else "incomplete frame"
            raise AcclaimParseError(
                f"{what} {fnums[-1]}: expected values for {', '.join(missing[:5])}"
                + (" ..." if len(missing) > 5 else ""),
                path=path,
                line=where,
            )
        rows.append(row)  # type: ignore[arg-type]
        return True

    for ln, raw in _iter_lines(text):
        s = _strip_comment(raw)
        if not s:
            continue
        last_line = ln
        if in_header:
            if s.startswith(":"):
                continue
            in_header = False
        toks = s.split()
        if len(toks) == 1 and toks[0].isascii() and toks[0].isdigit():
            if row is not None:
                finish(False)
            digits = toks[0].lstrip("0")
            if len(digits) > _MAX_FRAME_DIGITS:
                raise AcclaimParseError(
                    f"frame number {toks[0][:20]}{'...' if len(toks[0]) > 20 else ''} has more "
                    f"than {_MAX_FRAME_DIGITS} digits",
                    path=path,
                    line=ln,
                )
            fnum = int(digits or "0")
            if fnums and fnum <= fnums[-1]:
                raise AcclaimParseError(
                    f"frame {fnum} follows frame {fnums[-1]}: frame numbers must increase "
                    "(a frame is repeated or out of order)",
                    path=path,
                    line=ln,
                )
            if len(fnums) >= MAX_FRAMES:
                raise AcclaimParseError(
                    f"more than the {MAX_FRAMES:,} frames allowed", path=path, line=ln
                )
            fnums.append(fnum)
            row = np.zeros(nch, dtype=np.float64)
            seen = set()
            frame_line = ln
            continue
        if row is None:
            raise AcclaimParseError(
                f"expected a frame number, found {s[:40]!r}", path=path, line=ln
            )
        name = toks[0]
        b = index.get(name)
        if b is None:
            if name[0].isdigit() or name[0] in "+-.":
                raise AcclaimParseError(
                    f"expected a bone name or a frame number (an integer), found {name!r}",
                    path=path,
                    line=ln,
                )
            raise AcclaimParseError(
                f"bone {name!r} is not in the skeleton {skeleton.name!r}"
                + (f" ({skeleton.path})" if skeleton.path else ""),
                path=path,
                line=ln,
            )
        if b in seen:
            raise AcclaimParseError(
                f"bone {name!r} appears twice in frame {fnums[-1]}", path=path, line=ln
            )
        vals = toks[1:]
        if all_3dof and b != 0 and len(vals) == 3 and set(bones[b].dof) <= set(_ROT_DOFS):
            vals = [vals["xyz".index(d[1])] for d in bones[b].dof]
        if len(vals) != ndof[b]:
            dof = " ".join(bones[b].dof) or "none"
            raise AcclaimParseError(
                f"bone {name!r}: expected {ndof[b]} values (dof {dof}), found {len(vals)}",
                path=path,
                line=ln,
            )
        sl = slices[b]
        for k, t in enumerate(vals):
            row[sl.start + k] = _float(t, path, ln, f"bone {name!r} value")
        seen.add(b)
    if row is None:
        raise AcclaimParseError(
            "no frames found (expected a frame number line)", path=path, line=max(last_line, 1)
        )
    finish(True)
    if not rows:
        raise AcclaimParseError("no complete frame in the file", path=path, line=max(last_line, 1))
    return np.array(fnums[: len(rows)], dtype=np.int64), np.vstack(rows)


def write_amc(
    path: str | os.PathLike[str],
    skeleton: Skeleton,
    motion: Motion,
    *,
    overwrite: bool = False,
) -> Path:
    """Write ``motion`` as an AMC file (atomically; refuses to overwrite unless asked).

    motion : a :class:`Motion` of ``skeleton``, or a :class:`~smplmocap.capture.mocap.Capture` of its rig
    (``motion.to_capture()``, repaired by ``despike`` ...): its channels and frame numbers;
    skeleton : the :class:`Skeleton`, or the capture's rig (``capture.skeleton``).

    Bones are written in skeleton order, bones without dofs left out. Values are written with the
    shortest repr that reads back to the same float64, so ``read_amc`` reproduces them exactly.
    """
    if motion.channels.shape[1] != skeleton.num_channels:
        raise ValueError(
            f"motion has {motion.channels.shape[1]} channels, skeleton {skeleton.name!r} has {skeleton.num_channels}"
        )
    if isinstance(skeleton, Rig):  # a capture's tree (``capture.skeleton``): its joints' channels
        dofs = list(zip(skeleton.names, skeleton.channels))
    else:
        dofs = [(b.name, b.dof) for b in skeleton.bones]
    parts = ["%d"]
    for (name, dof), sl in zip(dofs, skeleton.channel_slices):
        if dof:
            parts.append(name + " %r" * (sl.stop - sl.start))
    template = "\n".join(parts) + "\n"
    unit = ":RADIANS" if motion.angle_unit == "rad" else ":DEGREES"
    header = f"# written by smplmocap\n:FULLY-SPECIFIED\n{unit}\n"
    out = Path(path)
    with atomic_open(out, "w", overwrite=overwrite, encoding="utf-8", newline="\n") as fh:
        fh.write(header)
        fnums = motion.frame_numbers.tolist()
        for fn, row in zip(fnums, motion.channels.tolist()):
            fh.write(template % (fn, *row))
    return out


# --------------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------------


def rest_positions(skeleton: Skeleton, *, scale: float | None = None) -> NDArray[np.float64]:
    """(B, 3) metres: far ends in the rest pose (all dofs zero): parent's + length * direction."""
    s = skeleton.scale if scale is None else float(scale)
    vec = np.array([b.direction * (b.length * s) for b in skeleton.bones]).reshape(-1, 3)
    rest = np.broadcast_to(np.eye(3), (1, len(vec), 3, 3))  # every world rotation is I at rest
    return chain_positions(rest, vec, skeleton.parents, skeleton.root_position[None] * s)[0]


def forward_kinematics(
    skeleton: Skeleton,
    motion: Motion | NDArray[np.float64],
    *,
    scale: float | None = None,
    angle_unit: str | None = None,
) -> FKResult:
    """World rotations and far-end positions of every bone in every frame (no loop over frames):
    :func:`smplmocap.capture.fk.forward_kinematics` of the motion's :class:`~smplmocap.capture.mocap.Capture`.

    motion : a :class:`Motion`, or a (F, C) channel matrix (then ``angle_unit`` defaults to the
        skeleton's unit and the rate to :data:`CMU_FPS`).
    scale : metres per length unit; default ``skeleton.scale`` (CMU: 0.0254 / units.length).
    Returns :class:`~smplmocap.capture.mocap.FKResult` with glob_rotmats (F, B, 3, 3), positions (F, B, 3)
    m (the far ends), starts (F, B, 3) m, root_position (F, 3) m.
    A :class:`~smplmocap.capture.mocap.Capture` (what ``smplmocap.load`` gives) is posed as it is, at
    ``scale`` if given (``skeleton`` is then its rig, or the skeleton it was read with).
    """
    if isinstance(motion, Capture):
        return capture_fk(motion.rescaled(scale), angle_unit=angle_unit)
    if isinstance(skeleton, Rig):  # a capture's rig and a channel matrix
        cap = Capture(skeleton, np.asarray(motion, np.float64), CMU_FPS)
        return capture_fk(cap.rescaled(scale), angle_unit=angle_unit)
    if isinstance(motion, Motion):
        channels = motion.channels
        unit = motion.angle_unit if angle_unit is None else angle_unit
        fps = motion.fps
    else:
        channels = np.asarray(motion, dtype=np.float64)
        unit = angle_unit or skeleton.units.get("angle", "deg")
        fps = CMU_FPS
    if channels.ndim != 2 or channels.shape[1] != skeleton.num_channels:
        raise ValueError(
            f"channels have shape {channels.shape}, expected (F, {skeleton.num_channels})"
        )
    if scale is not None and scale != skeleton.scale:
        _check_height(skeleton, float(scale))
    rig = skeleton.to_rig(scale=scale)
    return capture_fk(Capture(rig, channels, fps), angle_unit=unit)
