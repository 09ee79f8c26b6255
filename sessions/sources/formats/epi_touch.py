"""Importer of the Epi humanoid head touch recordings (real, labelled; ``evaluate --from DIR --dataset epi-touch``).

The set (a Lund University project, public repository ``axelholmqvist/humanoid-touch-classification``)
is two CSV files: ``training_data_x.csv``, 1,100 rows of 1,200 integers, and
``training_data_y.csv``, 1,100 labels 0..10 (``EPI_CLASSES``). One row is one touch: 12 electrodes
(conductive paint inside the head shell, MPR121-based touch board) x 100 samples over a nominal
3.5 s window, stored **electrode-major** (values 0..99 are electrode 0 over time, 100..199
electrode 1, ...). The recorder starts a row when it detects a touch; after 10 empty samples the rest
of the row is zero, so the zero padding marks the end of the touch.

``to_recording`` turns the set into the project's generic labelled-recording form
(``sessions.sources.formats.recording.ImportRecording``): each touch becomes 100 skin frames of 12
taxels at ``EPI_RATE_HZ`` (100 samples / 3.5 s = 28.57 Hz, nominal), followed by ``GAP_FRAMES``
idle (all-zero) frames so that touches that fill their whole window stay apart; one labelled
``Segment`` per touch (label = the native class name, ``trial`` = the row number). The frames are
then segmented by the project's own sensation stage (``perception.sensation.segment`` with
``EPI_SENSATION``) on the array layout ``EPI_PART`` (``touch_contacts``), so pressure and duration
are computed exactly as on the robot.

Scale and sensation parameters for this sensor (why):

- values are capacitance deltas, "roughly 0..300" (99.9th percentile of non-zero values 289, max
  678 in 6 rows): the sensor's full scale is taken as ``EPI_FULL_SCALE`` = 300 and the few larger
  values are clipped to it (counted in ``metadata["clipped_values"]``); frames are then on the
  ``*_comp`` scale 0..255 like every imported recording, and ``pressure`` is a fraction of 300.
- the board already sets 0..5 to 0, so 0 means "nothing there" and every non-zero value (>= 6)
  is a touch: dead band 0, onset 0.015 (4.5 sensor units, below the smallest non-zero value),
  offset 0 (a contact ends at the first all-zero sample);
- ``min_frames`` = 1: a tap lasts 1..3 samples at 28.6 Hz (the iCub default of 3 frames would drop
  most taps) and the board's dead band has already removed noise spikes;
- ``max_frames`` = 100: one recording window.

The electrode placement on the shell is not published: ``EPI_POSITIONS`` is a schematic 3 x 4 grid
(40 mm pitch) that only serves drawing and the contact centroid; no feature depends on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception.constants import COMP_FULL_SCALE
from perception.errors import BadInputError
from perception.events import Contact
from perception.layout import register_layout
from perception.sensation import segment
from perception.sensation_settings import SensationParams
from .recording import ImportRecording
from .segments import Segment
from .validation import make_recording

#: Native classes, in label order (training_data_y.csv values 0..10).
EPI_CLASSES: tuple[str, ...] = (
    "hold",
    "rub",
    "pat",
    "pick",
    "poke",
    "press",
    "scratch",
    "slap",
    "stroke",
    "tap",
    "tickle",
)
N_ELECTRODES: int = 12
N_SAMPLES: int = 100
WINDOW_S: float = 3.5
#: Nominal sample rate (100 samples in 3.5 s; not measured by the recorder).
EPI_RATE_HZ: float = N_SAMPLES / WINDOW_S
#: Sensor value taken as full scale (values above are clipped), see the module docstring.
EPI_FULL_SCALE: float = 300.0
#: Idle frames inserted between touches in the recording (the recorder's own 10 empty samples).
GAP_FRAMES: int = 10
#: Layout name of the 12-electrode array (registered with ``perception.layout.register_layout``).
EPI_PART: str = "epi_head"
#: Schematic electrode positions, mm: a 3 x 4 grid at 40 mm pitch (the real placement is not published).
EPI_POSITIONS: np.ndarray = np.stack(np.meshgrid(np.arange(4) * 40.0, np.arange(3) * 40.0), -1).reshape(-1, 2)
#: Sensation parameters for this sensor (module docstring says why).
EPI_SENSATION = SensationParams(
    onset=0.015,
    offset=0.0,
    deadband=0.0,
    min_frames=1,
    max_frames=N_SAMPLES,
    rate_hz=EPI_RATE_HZ,
    full_scale=COMP_FULL_SCALE,
)
#: The default mapping onto the paper's four touch types (a stated choice, not a fact).
DEFAULT_MAPPING: dict[str, str] = {"press": "hard", "pat": "soft", "stroke": "caress", "pick": "pinch"}
#: Named mappings for ``--label-mapping``.
MAPPINGS: dict[str, dict[str, str]] = {
    "default": DEFAULT_MAPPING,
    # the data set README's "plausible mapping": press or slap -> hard, pat or tap -> soft
    "readme": {"press": "hard", "slap": "hard", "pat": "soft", "tap": "soft", "stroke": "caress", "pick": "pinch"},
}
X_FILE, Y_FILE = "training_data_x.csv", "training_data_y.csv"

register_layout(EPI_PART, EPI_POSITIONS, neighbour_distance=45.0)


@dataclass(frozen=True, eq=False)
class EpiTouchSet:
    """The raw set as read from the CSV files.

    Attributes:
        raw: shape ``(N, 1200)`` int64, one row per touch, electrode-major, sensor units.
        labels: shape ``(N,)`` int64, indices into ``EPI_CLASSES``.
        path: the folder read.
    """

    raw: np.ndarray
    labels: np.ndarray
    path: str

    @property
    def n_touches(self) -> int:
        return int(len(self.labels))

    def touch_frames(self, i: int) -> np.ndarray:
        """Touch ``i`` as frames, shape ``(100, 12)``: sample-major, one column per electrode."""
        return touch_frames(self.raw[i])


def touch_frames(row: np.ndarray) -> np.ndarray:
    """One electrode-major row (1,200 values) as frames, shape ``(100, 12)`` (time, electrode)."""
    return np.asarray(row).reshape(N_ELECTRODES, N_SAMPLES).T


def active_samples(raw: np.ndarray) -> np.ndarray:
    """Active length of each touch (index of the last non-zero sample + 1, 0 if empty), shape ``(N,)``."""
    frames = np.asarray(raw).reshape(len(raw), N_ELECTRODES, N_SAMPLES)
    active = frames.max(axis=1) > 0  # (N, 100)
    last = N_SAMPLES - np.argmax(active[:, ::-1], axis=1)
    return np.where(active.any(axis=1), last, 0)


def _parse_csv(path: Path, columns: int) -> np.ndarray:
    """Integers of a comma-separated file, one row per line, shape ``(rows, columns)``; one-line errors."""
    try:
        if path.stat().st_size == 0:
            raise BadInputError(f"epi-touch: {path} is empty")
        values = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    except ValueError:
        _diagnose(path, columns)  # raises the line-precise error
        raise BadInputError(f"epi-touch: {path}: not a comma-separated table of numbers") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInputError(f"epi-touch: cannot read {path}: {exc}") from None
    if values.shape[0] == 0:
        raise BadInputError(f"epi-touch: {path} has no rows")
    if values.shape[1] != columns:
        _diagnose(path, columns)
        raise BadInputError(f"epi-touch: {path}: {values.shape[1]} values a row, expected {columns}")
    bad = ~np.isfinite(values) | (values != np.round(values))
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise BadInputError(f"epi-touch: {path}:{r + 1}: value {values[r, c]!r} is not an integer")
    return values.astype(np.int64)


def _diagnose(path: Path, columns: int) -> None:
    """Find the first bad line of a table numpy could not read and raise a one-line error."""
    with open(path, errors="replace") as fh:
        for n, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            cells = line.split(",")
            if len(cells) != columns:
                what = f"{N_ELECTRODES} electrodes x {N_SAMPLES} samples" if columns > 1 else "one label a line"
                raise BadInputError(f"epi-touch: {path}:{n}: {len(cells)} values, expected {columns} ({what})")
            for c in cells:
                try:
                    float(c)
                except ValueError:
                    raise BadInputError(f"epi-touch: {path}:{n}: not a number: {c.strip()[:20]!r}") from None


def read_epi_touch(path) -> EpiTouchSet:
    """Read and validate the two CSV files of the set in folder ``path``.

    Raises ``BadInputError`` with a one-line reason for a missing folder or file, a row of the
    wrong length, a non-integer, a negative value, a label outside 0..10, or files of different
    lengths.
    """
    folder = Path(path)
    if not folder.exists():
        raise BadInputError(f"epi-touch: data folder not found: {folder}")
    if not folder.is_dir():
        raise BadInputError(f"epi-touch: not a folder: {folder} (give the folder holding {X_FILE} and {Y_FILE})")
    y_path, x_path = folder / Y_FILE, folder / X_FILE
    for p in (x_path, y_path):
        if not p.is_file():
            raise BadInputError(f"epi-touch: missing {p.name} in {folder}")
    y = _parse_csv(y_path, 1)[:, 0]
    raw = _parse_csv(x_path, N_ELECTRODES * N_SAMPLES)
    if len(raw) != len(y):
        raise BadInputError(f"epi-touch: {X_FILE} has {len(raw)} touches but {Y_FILE} has {len(y)} labels")
    if y.min() < 0 or y.max() >= len(EPI_CLASSES):
        k = int(np.flatnonzero((y < 0) | (y >= len(EPI_CLASSES)))[0])
        raise BadInputError(f"epi-touch: {y_path}:{k + 1}: label {y[k]} outside 0..{len(EPI_CLASSES) - 1}")
    if raw.min() < 0:
        r, c = np.argwhere(raw < 0)[0]
        raise BadInputError(
            f"epi-touch: {x_path}:{r + 1}: negative value {raw[r, c]} (electrode {c // N_SAMPLES}, "
            f"sample {c % N_SAMPLES}); values are capacitance deltas >= 0"
        )
    return EpiTouchSet(raw=raw, labels=y, path=str(folder))


def to_recording(data: EpiTouchSet, gap_frames: int = GAP_FRAMES) -> ImportRecording:
    """The set as one ``ImportRecording`` of the 12-electrode array (module docstring).

    Touch ``i`` occupies frames ``i * (100 + gap_frames) ...`` + 100; its segment spans its 100
    samples (``start`` = first sample, ``end`` = last sample time), label = native class name,
    ``trial`` = ``i``. Values above ``EPI_FULL_SCALE`` are clipped; the recording's ``full_scale``
    is ``EPI_FULL_SCALE`` so the frames are rescaled to 0..255.
    """
    n = data.n_touches
    stride = N_SAMPLES + gap_frames
    frames = np.zeros((n, stride, N_ELECTRODES), dtype=np.float64)
    frames[:, :N_SAMPLES, :] = data.raw.reshape(n, N_ELECTRODES, N_SAMPLES).transpose(0, 2, 1)
    clipped = int(np.count_nonzero(frames > EPI_FULL_SCALE))
    np.minimum(frames, EPI_FULL_SCALE, out=frames)
    t = np.arange(n * stride) / EPI_RATE_HZ
    starts = np.arange(n) * stride / EPI_RATE_HZ
    segments = [
        Segment(float(s), float(s + (N_SAMPLES - 1) / EPI_RATE_HZ), EPI_CLASSES[int(c)], i)
        for i, (s, c) in enumerate(zip(starts, data.labels))
    ]
    meta = {
        "sensor": "Epi humanoid head: conductive paint + MPR121-based touch board, 12 electrodes, "
        "capacitance delta (baseline - filtered)",
        "source": "axelholmqvist/humanoid-touch-classification @ 06004d3142383a82684464c029c6c71d8821e567",
        "folder": data.path,
        "rate_hz": EPI_RATE_HZ,
        "rate_nominal": True,
        "window_s": WINDOW_S,
        "samples_per_touch": N_SAMPLES,
        "gap_frames": gap_frames,
        "sensor_full_scale": EPI_FULL_SCALE,
        "clipped_values": clipped,
        "classes": list(EPI_CLASSES),
        "layout": EPI_PART,
        "layout_note": "schematic 3 x 4 grid, 40 mm pitch (placement not published)",
    }
    return make_recording(
        frames.reshape(-1, N_ELECTRODES),
        t,
        positions=EPI_POSITIONS,
        segments=segments,
        full_scale=EPI_FULL_SCALE,
        metadata=meta,
        allow_unknown_labels=True,
    )


def load_epi_touch(path) -> ImportRecording:
    """``to_recording(read_epi_touch(path))``."""
    return to_recording(read_epi_touch(path))


@dataclass(frozen=True, eq=False)
class EpiContacts:
    """Contacts the sensation stage found in the recording, assigned to their touches.

    Attributes:
        contacts: the ``Contact`` events, in time order.
        touch: shape ``(M,)`` int, the touch (row) each contact belongs to.
        labels: shape ``(N,)`` int, native class of each touch (index into ``EPI_CLASSES``).
        contacts_per_touch: shape ``(N,)`` int.
        window_full: shape ``(N,)`` bool, the touch was still active at the last sample of its
            window (the recorder cut it; its duration is a lower bound).
        params: the sensation parameters used.
    """

    contacts: tuple[Contact, ...]
    touch: np.ndarray
    labels: np.ndarray
    contacts_per_touch: np.ndarray
    window_full: np.ndarray
    params: SensationParams

    def features(self, names=("pressure", "duration")) -> np.ndarray:
        """Shape ``(M, len(names))`` float64, the named contact features."""
        return np.array([c.features(tuple(names)) for c in self.contacts]).reshape(len(self.contacts), len(names))


def touch_contacts(rec: ImportRecording, params: SensationParams = EPI_SENSATION) -> EpiContacts:
    """Segment a recording made by ``to_recording`` and assign each contact to its touch."""
    contacts = segment(rec.frames, rec.t, EPI_PART, params, seq=rec.seq)
    seg_start = np.array([s.start for s in rec.segments])
    seg_end = np.array([s.end for s in rec.segments])
    t0 = np.array([c.t_start for c in contacts])
    touch = np.searchsorted(seg_start, t0, side="right") - 1
    # a contact must lie inside its touch's window (the idle gap between touches guarantees it)
    t1 = np.array([c.t_end for c in contacts])
    if len(contacts) and (np.any(touch < 0) or np.any(t1 > seg_end[touch] + 1e-9)):
        raise BadInputError("epi-touch: a contact spans two touches (recording not made by to_recording?)")
    n = len(rec.segments)
    labels = np.array([EPI_CLASSES.index(s.label) for s in rec.segments], dtype=np.int64)
    last = np.array([rec.frames[rec.segment_slice(s)][-1].max() > 0 for s in rec.segments], dtype=bool)
    return EpiContacts(
        contacts=tuple(contacts),
        touch=touch.astype(np.int64),
        labels=labels,
        contacts_per_touch=np.bincount(touch, minlength=n).astype(np.int64),
        window_full=last,
        params=params,
    )
