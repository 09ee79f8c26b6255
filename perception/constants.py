"""Single source of truth for the constants every stage shares.

Touch classes, features, thresholds and the paper's reported figures come from the paper (its
sections are cited below; the reference is in README.md); skin port sizes and triangle structure
come from ``docs/icub.md`` section 1.
"""

from __future__ import annotations

# --- touch classes (paper section II-C; K = 4) -------------------------------------------------
TOUCH_CLASSES: tuple[str, ...] = ("hard", "soft", "caress", "pinch")
N_CLASSES: int = len(TOUCH_CLASSES)
#: The one colour table of the classes (RGB 0..255): the Rerun views, the HTML reports and every
#: matplotlib plot draw a class in this colour (Okabe-Ito hues, distinguishable with colour blindness).
CLASS_COLORS: dict[str, tuple[int, int, int]] = {
    "hard": (213, 94, 0),  # vermilion
    "soft": (0, 158, 115),  # bluish green
    "caress": (86, 180, 233),  # sky blue
    "pinch": (204, 121, 167),  # reddish purple
}
#: Colour of anything without a class (no instructed touch, undecided).
NO_CLASS_COLOR: tuple[int, int, int] = (160, 160, 160)


def class_hex(name: str | None) -> str:
    """``CLASS_COLORS[name]`` as ``#rrggbb`` (matplotlib, HTML); grey for an unknown name."""
    r, g, b = CLASS_COLORS.get(name or "", NO_CLASS_COLOR)
    return f"#{r:02x}{g:02x}{b:02x}"


# --- contact features ---------------------------------------------------------------------------
#: The paper's two contact features (section II-B), in canonical order: the synthetic sets, the
#: paper's experiment and the shipped model use exactly these.
PAPER_FEATURES: tuple[str, ...] = ("pressure", "duration")
#: Feature names in canonical order (a model over any subset uses this order). The paper's two
#: first; the rest are computed at contact end by ``perception.features`` (docs/PERCEPTION.md).
FEATURES: tuple[str, ...] = PAPER_FEATURES + (
    "peak",
    "sustain",
    "area",
    "area_mm2",
    "mean_area_mm2",
    "travel",
    "speed",
    "spread",
    "peaks",
    "rise_time",
    "fall_time",
)
#: Unit (and meaning) of each feature. Layout units are mm: iCub parts are laid out in skinGui
#: units (about 1 mm on the robot, ``perception.layout``) and a registered array's positions are
#: taken to be mm (docs/formats.md).
FEATURE_UNITS: dict[str, str] = {
    "pressure": "normalised (0..1 of the 255 full scale of a *_comp taxel)",
    "duration": "s",
    "peak": "normalised (0..1 of full scale), largest taxel value of the contact",
    "sustain": "fraction (mean / peak activation: near 1 held flat, near 0 a brief spike)",
    "area": "taxels (largest number active at once)",
    "area_mm2": "mm^2 (area x the layout's taxel pitch squared)",
    "mean_area_mm2": "mm^2 (mean number of active taxels x pitch squared)",
    "travel": "mm (path length of the pressure centroid)",
    "speed": "mm/s (travel / duration)",
    "spread": "mm (pressure-weighted RMS distance of the active taxels from their frame's centroid)",
    "peaks": "count (pressure peaks: rises and falls of the activation by half its peak, at least onset - offset)",
    "rise_time": "s (first frame to the first frame of peak activation)",
    "fall_time": "s (last frame of peak activation to the last frame)",
}
#: Named feature sets: name -> features used (canonical order). The paper's three (Fig. 8), then
#: sets beyond the paper: ``intensity`` (how hard and how it builds up), ``spatial`` (where and how
#: the pressure moves), ``temporal`` (rhythm), ``all``. ``all`` leaves out ``area`` (taxels): on one
#: array it is ``area_mm2`` divided by a constant, so it adds nothing but a singular direction.
#: Each also exists as ``log-<name>``: the same features with the class Gaussians on their log scale
#: (``perception.model``, transform ``"log"``), a model the searches choose beside the plain one.
_MEASURED_SCALE_SETS: dict[str, tuple[str, ...]] = {
    "duration": ("duration",),
    "pressure": ("pressure",),
    "both": PAPER_FEATURES,
    "intensity": ("pressure", "duration", "peak", "sustain"),
    "spatial": ("pressure", "duration", "area_mm2", "mean_area_mm2", "travel", "speed", "spread"),
    "temporal": ("pressure", "duration", "peak", "sustain", "peaks", "rise_time", "fall_time"),
    "all": tuple(f for f in FEATURES if f != "area"),
}
#: Prefix of a feature set whose class Gaussians live on the features' log scale.
LOG_SCALE_PREFIX = "log-"
FEATURE_SETS: dict[str, tuple[str, ...]] = {
    **_MEASURED_SCALE_SETS,
    **{LOG_SCALE_PREFIX + name: fs for name, fs in _MEASURED_SCALE_SETS.items()},
}
#: The models ``calibrate`` and ``evaluate --feature-sets auto`` choose among by default: every set on
#: the log scale. Offering both scales doubles the models one noisy inner score picks from and lost
#: more than the log scale gains (docs/CALIBRATION.md, "The log scale"); each search takes
#: ``--feature-sets`` to change it.
SEARCHED_FEATURE_SETS: tuple[str, ...] = tuple(LOG_SCALE_PREFIX + name for name in _MEASURED_SCALE_SETS)
#: The feature sets of the paper (``experiment``, the synthetic sets, the default evaluation).
PAPER_FEATURE_SETS: tuple[str, ...] = ("duration", "pressure", "both")

# --- sequential decision ------------------------------------------------------------------------
#: Belief thresholds of the paper, {0.0, 0.05, ..., 0.95, 0.99}.
PAPER_THRESHOLDS: tuple[float, ...] = tuple(round(0.05 * i, 2) for i in range(20)) + (0.99,)
#: Thresholds of the paper's real-robot experiment (III-B).
ROBOT_THRESHOLDS: tuple[float, ...] = (0.3, 0.9)
#: A trial that has not crossed the threshold after this many contacts ends as forced/undecided.
DEFAULT_MAX_CONTACTS_PER_TRIAL: int = 20

# --- the paper's reported figures ---------------------------------------------------------------
PAPER_SIMULATED_ACCURACY_AT_099: dict[str, float] = {"duration": 0.5315, "pressure": 0.8720, "both": 0.95}
PAPER_SIMULATED_ITERATIONS: int = 5000
PAPER_ROBOT_ACCURACY: dict[float, float] = {0.3: 0.700, 0.9: 0.895}
PAPER_TRIALS_PER_TOUCH: int = 20

# --- iCub skin (docs/icub.md section 1) ---------------------------------------------------------
#: Values per skin part on the port (12 per triangle slot, thermal pads and empty slots included).
SKIN_PART_SIZES: dict[str, int] = {
    "left_hand": 192,
    "left_forearm": 384,
    "left_upper_arm": 768,
    "right_hand": 192,
    "right_forearm": 384,
    "right_upper_arm": 768,
    "torso": 768,
}
#: Our part name -> the port suffix the robot uses (``/icub/skin/<suffix>_comp``).
SKIN_PORT_SUFFIX: dict[str, str] = {
    "left_hand": "left_hand",
    "left_forearm": "left_forearm",
    "left_upper_arm": "left_arm",
    "right_hand": "right_hand",
    "right_forearm": "right_forearm",
    "right_upper_arm": "right_arm",
    "torso": "torso",
}

#: The whole upper body (2x192 + 2x384 + 2x768 + 768 = 3,456 values).
UPPER_BODY_PARTS: tuple[str, ...] = tuple(SKIN_PART_SIZES)
TRIANGLE_SIZE: int = 12
#: Offsets of the two thermal pads inside each 12-value triangle.
THERMAL_PAD_OFFSETS: tuple[int, ...] = (6, 10)
#: Full scale of a compensated (``*_comp``) taxel value: 0 = no touch, 255 = maximum.
COMP_FULL_SCALE: float = 255.0
#: Nominal publication rate of the ``*_comp`` ports (20 ms period).
SKIN_RATE_HZ: float = 50.0

#: Where the paper collected its training data.
TRAINING_PART: str = "left_upper_arm"

# --- Lab Streaming Layer (docs/live.md) ---------------------------------------------------------
#: LSL stream types: the skin (``simulate-skin --lsl``, ``lsl:`` sources) and the session's events.
LSL_TACTILE_TYPE: str = "Tactile"
LSL_MARKER_TYPE: str = "Markers"
#: Default name of the session's marker stream (``run --lsl-markers``).
LSL_MARKER_NAME: str = "touch-emotion-markers"

# --- iCub face (docs/icub.md section 4) ---------------------------------------------------------
#: The face's RPC input (``emotionInterface --name /icub/face/emotions``; docs/icub.md 4.2).
FACE_EMOTIONS_PORT: str = "/icub/face/emotions/in"
