"""The participant protocol: which touch is instructed in which trial, under which threshold.

A session is a participant pseudonym + a ``Protocol`` + its thresholds. The default is the paper's
real-robot experiment (III-B): 20 trials per touch type (80 trials) for each belief threshold in
{0.3, 0.9}, 160 trials in all, each threshold run as one block.

Order of the trials inside each threshold block:

- ``blocked``: the touches one after the other, ``trials_per_touch`` of each, in ``touches`` order.
- ``randomised``: a random permutation from ``seed`` (numpy ``default_rng``); the seed is recorded
  in the session metadata, so the order is reproducible.
- ``counterbalanced``: blocked by touch, the block order taken from row ``participant_index mod K``
  of a balanced Latin square (each touch in each position, and each touch following each other
  touch, equally often across participants); the threshold order is rotated every K participants,
  so a full counterbalancing cycle is ``K * len(thresholds)`` participants.

A trial ends with a decision (max posterior > threshold) or, forced and undecided, at the cap:
``max_contacts`` contacts (``constants.DEFAULT_MAX_CONTACTS_PER_TRIAL``) or ``max_trial_s`` seconds
of source time since the trial start, whichever comes first.

The data-collection protocol (``name="collect"``, ``touch-emotion collect``, the paper's II-B) is
the same plan with one block at ``COLLECT_THRESHOLD`` (1.0: the posterior can never exceed it, the
robot never decides): ``trials_per_touch`` touches of each class, each trial one instructed touch
whose window ends at the operator's "done" key, after ``quiet_s`` seconds without contact once a
contact has ended, or at ``max_trial_s`` (``sessions.session.trial.CollectTrial``).

The free-interaction protocol (``name="free"``, ``touch-emotion run --free``) instructs nothing:
the participant touches as they like and the robot perceives continuously at one threshold. Each
decision (or a belief forced at ``max_contacts`` / ``max_trial_s``) ends one uninstructed "trial"
(a decision window) and the next starts at once from the uniform prior, or from the last posterior
with ``keep_posterior`` (the paper's accumulation, carried across touches). The session ends after
``duration_s`` seconds of source time, after ``session_contacts`` contacts, or by the operator.
"""

from __future__ import annotations

import re
import secrets
from dataclasses import asdict, dataclass

import numpy as np

from perception.constants import (
    DEFAULT_MAX_CONTACTS_PER_TRIAL,
    PAPER_TRIALS_PER_TOUCH,
    ROBOT_THRESHOLDS,
    TOUCH_CLASSES,
)
from perception.decision import check_threshold
from perception.errors import ConfigError
from recorder.folder import COLLECT, RUN, session_kind

ORDERS: tuple[str, ...] = ("randomised", "blocked", "counterbalanced")
#: Documented time cap of a trial (source time, s): a participant who stops touching does not hang it.
DEFAULT_MAX_TRIAL_S: float = 60.0
#: Pause between the end of a trial and the next instruction (source time, s).
DEFAULT_INTER_TRIAL_PAUSE_S: float = 0.5
#: Protocol names: the paper's real-robot protocol (III-B), data collection (II-B) and free interaction.
PROTOCOL_NAMES: tuple[str, ...] = ("robot", "collect", "free")
#: The fields only a free session has (``to_dict`` writes them for it alone, so the paper's
#: protocols record exactly what they did before free sessions existed).
FREE_FIELDS: tuple[str, ...] = ("duration_s", "session_contacts", "keep_posterior")
#: The one "threshold" of a collection session: never exceeded (eq. 5 is strict), so no decision.
COLLECT_THRESHOLD: float = 1.0
#: A collection trial ends this long (source time, s) after its last contact ended, with none open.
DEFAULT_QUIET_S: float = 1.0


@dataclass(frozen=True)
class TrialSpec:
    """One planned trial.

    Attributes:
        trial: trial number, 1-based, unique within the session.
        threshold: belief threshold in force for the trial.
        instructed: the touch class the participant is asked to perform.
    """

    trial: int
    threshold: float
    instructed: str


def balanced_latin_square(n: int) -> list[list[int]]:
    """Rows of a balanced (Williams) Latin square of order ``n``.

    For even ``n`` there are ``n`` rows; for odd ``n`` the ``n`` rows are followed by their reverses
    (``2n`` rows), which is what first-order carry-over balance needs.
    """
    if n < 1:
        raise ConfigError("a Latin square needs at least one element")
    first = [0]
    lo, hi = 1, n - 1
    for j in range(1, n):
        if j % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(x + r) % n for x in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


@dataclass(frozen=True)
class Protocol:
    """A session's trial plan (immutable; ``to_dict``/``from_dict`` round-trip through JSON).

    Attributes:
        trials_per_touch: trials of each instructed touch, per threshold.
        touches: the instructed touch set, a subset of ``constants.TOUCH_CLASSES``.
        thresholds: belief thresholds, one block each, in this order (before counterbalancing).
        order: ``"randomised"``, ``"blocked"`` or ``"counterbalanced"`` (see module docstring).
        seed: seed of the randomised order (None -> drawn by ``resolved()``; always recorded).
        participant_index: the participant's index for counterbalancing (0-based).
        inter_trial_pause_s: pause between trials, s of source time.
        max_contacts: contact cap of a trial.
        max_trial_s: time cap of a trial, s of source time.
        name: ``"robot"`` (decisions), ``"collect"`` (labelled touches, no decisions) or ``"free"``
            (no instruction, continuous decisions at ``thresholds[0]``; see module docstring).
        quiet_s: collection only: quiet period that ends a trial, s (0: only "done" or the cap).
        duration_s: free only: the session's length, s of source time (None: until the operator
            ends it or the contact cap).
        session_contacts: free only: the session ends after this many contacts (None: no cap).
        keep_posterior: free only: a decision's posterior is the prior of the next decision window
            (default False: each decision starts a new belief from the uniform prior).
    """

    trials_per_touch: int = PAPER_TRIALS_PER_TOUCH
    touches: tuple[str, ...] = TOUCH_CLASSES
    thresholds: tuple[float, ...] = ROBOT_THRESHOLDS
    order: str = "randomised"
    seed: int | None = None
    participant_index: int = 0
    inter_trial_pause_s: float = DEFAULT_INTER_TRIAL_PAUSE_S
    max_contacts: int = DEFAULT_MAX_CONTACTS_PER_TRIAL
    max_trial_s: float = DEFAULT_MAX_TRIAL_S
    name: str = "robot"
    quiet_s: float = DEFAULT_QUIET_S
    duration_s: float | None = None
    session_contacts: int | None = None
    keep_posterior: bool = False

    @classmethod
    def free(cls, threshold: float, **kw) -> Protocol:
        """The free-interaction protocol at one belief threshold (no instructed touches)."""
        return cls(thresholds=(threshold,), name="free", inter_trial_pause_s=kw.pop("inter_trial_pause_s", 0.0), **kw)

    @property
    def is_free(self) -> bool:
        return self.name == "free"

    @classmethod
    def collect(cls, touches_per_class: int = PAPER_TRIALS_PER_TOUCH, **kw) -> Protocol:
        """The data-collection protocol: ``touches_per_class`` instructed touches of each class."""
        return cls(trials_per_touch=touches_per_class, thresholds=(COLLECT_THRESHOLD,), name="collect", **kw)

    @property
    def decides(self) -> bool:
        return self.name != "collect"

    @property
    def kind(self) -> str:
        """The session kind this protocol makes (``recorder.folder.SESSION_KINDS``; ``session.json`` ``"kind"``)."""
        return RUN if self.decides else COLLECT

    @classmethod
    def from_session(cls, metadata: dict) -> Protocol:
        """The protocol a session recorded, its name following the session's kind
        (``recorder.folder.session_kind``: the one source of truth; a folder without ``"kind"``
        falls back to the protocol's own name). Raises ``ConfigError`` (one line)."""
        recorded = metadata.get("protocol") if isinstance(metadata, dict) else None
        if not isinstance(recorded, dict):
            raise ConfigError("session.json holds no protocol")
        if session_kind(metadata) == COLLECT:
            name = "collect"
        else:  # a run: the paper's protocol, or free interaction (also a run: the robot decides)
            name = "free" if recorded.get("name") == "free" else "robot"
        return cls.from_dict({**recorded, "name": name})

    def __post_init__(self):
        object.__setattr__(self, "touches", tuple(self.touches))
        object.__setattr__(self, "thresholds", tuple(float(t) for t in self.thresholds))
        if int(self.trials_per_touch) != self.trials_per_touch or self.trials_per_touch < 1:
            raise ConfigError(f"trials per touch must be a positive integer, not {self.trials_per_touch!r}")
        if not self.touches:
            raise ConfigError("the touch set is empty")
        unknown = [t for t in self.touches if t not in TOUCH_CLASSES]
        if unknown:
            raise ConfigError(f"unknown touch {unknown[0]!r}; known touches: {', '.join(TOUCH_CLASSES)}")
        if len(set(self.touches)) != len(self.touches):
            raise ConfigError("the touch set lists a touch twice")
        if not self.thresholds:
            raise ConfigError("no belief threshold given")
        if self.name not in PROTOCOL_NAMES:
            raise ConfigError(f"unknown protocol {self.name!r}; known: {', '.join(PROTOCOL_NAMES)}")
        if self.name == "collect":
            if self.thresholds != (COLLECT_THRESHOLD,):
                raise ConfigError("a collection protocol has no belief threshold (it never decides)")
            if not (self.quiet_s >= 0):
                raise ConfigError("the quiet period must be >= 0 s")
        else:
            for th in self.thresholds:
                check_threshold(th)
        if self.name == "free":
            if len(self.thresholds) != 1:
                raise ConfigError("a free session decides at one belief threshold (give one --threshold)")
            if self.duration_s is not None and not (float(self.duration_s) > 0):
                raise ConfigError(f"the free session's duration must be > 0 s, not {self.duration_s!r}")
            if self.session_contacts is not None and (
                int(self.session_contacts) != self.session_contacts or self.session_contacts < 1
            ):
                raise ConfigError(
                    f"the session's contact cap must be a positive integer, not {self.session_contacts!r}"
                )
        elif self.duration_s is not None or self.session_contacts is not None or self.keep_posterior:
            raise ConfigError("a duration, a session contact cap and keep-posterior are for free sessions only")
        if len(set(self.thresholds)) != len(self.thresholds):
            raise ConfigError("a belief threshold is listed twice")
        if self.order not in ORDERS:
            raise ConfigError(f"unknown order {self.order!r}; choose one of {', '.join(ORDERS)}")
        if self.seed is not None and (int(self.seed) != self.seed or self.seed < 0):
            raise ConfigError(f"seed must be a non-negative integer, not {self.seed!r}")
        if self.participant_index < 0:
            raise ConfigError("participant index must be >= 0")
        if not (self.inter_trial_pause_s >= 0):
            raise ConfigError("inter-trial pause must be >= 0 s")
        if self.max_contacts < 1:
            raise ConfigError("the contact cap must be at least 1")
        if not (self.max_trial_s > 0):
            raise ConfigError("the trial time cap must be > 0 s")

    @property
    def n_trials(self) -> int:
        if self.is_free:
            return 0  # nothing is planned: a decision window per decision
        return self.trials_per_touch * len(self.touches) * len(self.thresholds)

    def resolved(self) -> Protocol:
        """This protocol with a concrete seed (drawn from the OS when None), so it can be recorded."""
        if self.seed is not None:
            return self
        return Protocol(**{**self.to_dict(), "seed": secrets.randbits(32)})

    def threshold_order(self) -> tuple[float, ...]:
        if self.order != "counterbalanced":
            return self.thresholds
        k = len(self.touches)
        shift = (self.participant_index // k) % len(self.thresholds)
        return self.thresholds[shift:] + self.thresholds[:shift]

    def _block(self, block: int) -> list[str]:
        n, touches = self.trials_per_touch, self.touches
        if self.order == "blocked":
            return [t for t in touches for _ in range(n)]
        if self.order == "counterbalanced":
            rows = balanced_latin_square(len(touches))
            row = rows[self.participant_index % len(rows)]
            return [touches[i] for i in row for _ in range(n)]
        if self.seed is None:
            raise ConfigError("a randomised protocol needs a seed; call resolved() first")
        # one independent stream per threshold block, so a block's order does not depend on the others
        rng = np.random.default_rng([int(self.seed), block])
        plan = np.repeat(np.arange(len(touches)), n)
        return [touches[i] for i in rng.permutation(plan)]

    def trials(self) -> list[TrialSpec]:
        """The whole plan, trial numbers 1..n_trials, deterministic from the fields (a free session
        plans none: its decision windows come as the participant touches)."""
        out: list[TrialSpec] = []
        if self.is_free:
            return out
        for block, th in enumerate(self.threshold_order()):
            block_index = self.thresholds.index(th)
            for touch in self._block(block_index):
                out.append(TrialSpec(trial=len(out) + 1, threshold=th, instructed=touch))
        return out

    def to_dict(self) -> dict:
        d = asdict(self)
        d["touches"] = list(self.touches)
        d["thresholds"] = list(self.thresholds)
        if not self.is_free:
            for k in FREE_FIELDS:
                del d[k]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Protocol:
        try:
            known = {f for f in cls.__dataclass_fields__}
            return cls(**{k: v for k, v in d.items() if k in known})
        except TypeError as exc:
            raise ConfigError(f"invalid protocol in session metadata: {exc}") from None


# --- participant pseudonym ----------------------------------------------------------------------

_EMAIL = re.compile(r"[^@\s]+@[^@\s]+")
_PLAIN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,39}$")
_NAME_PART = re.compile(r"^[^\W\d_]{2,}$")
#: A calendar date (a birth date identifies): 1985-03-12, 12.03.1985, 12-3-85, 19850312.
_DATE = re.compile(
    r"(?<!\d)(?:(?:19|20)\d{2}[-_.](?:0?[1-9]|1[0-2])[-_.](?:0?[1-9]|[12]\d|3[01])"
    r"|(?:0?[1-9]|[12]\d|3[01])[-_.](?:0?[1-9]|1[0-2])[-_.](?:\d{4}|\d{2})"
    r"|(?:19|20)\d{2}(?:0[1-9]|1[0-2])(?:0[1-9]|[12]\d|3[01]))(?!\d)"
)
#: Six or more digits in a row: the shape of national insurance, social security, patient, phone
#: and passport numbers (e.g. AB123456C); a study's own codes are short (P07, S012).
_ID_DIGITS = re.compile(r"\d{6,}")


def check_pseudonym(name: str, force: bool = False) -> str:
    """Return ``name`` (stripped) if it is usable as a participant pseudonym, else raise ``ConfigError``.

    Recordings must hold pseudonyms only. Refused unless ``force``: anything that looks like an
    e-mail address, or like a full name (two or more purely alphabetic words, e.g. ``"Jane Doe"``,
    ``"jane.doe"``, ``"Jane_Doe"``), a calendar date (``1985-03-12``, ``12.03.1985``, ``19850312``),
    six or more digits in a row, separators aside (ID, insurance and phone numbers such as
    ``AB123456C``), or anything but letters, digits, ``_ . -`` (at most 40).
    Always refused: an empty name, path separators or control characters.
    """
    name = (name or "").strip()
    if not name:
        raise ConfigError("the participant pseudonym is empty")
    if any(c in name for c in "/\\") or any(ord(c) < 32 for c in name) or len(name) > 80:
        raise ConfigError(f"participant pseudonym {name!r} holds a path separator, a control character or is too long")
    if force:
        return name
    hint = "; use a pseudonym such as P07 (or --force-pseudonym)"
    if _EMAIL.search(name):
        raise ConfigError(f"participant {name!r} looks like an e-mail address{hint}")
    if _DATE.search(name):
        raise ConfigError(f"participant {name!r} holds a date (a birth date identifies a person){hint}")
    if _ID_DIGITS.search(name.replace("-", "").replace(" ", "").replace(".", "").replace("_", "")):
        raise ConfigError(f"participant {name!r} looks like an ID or phone number (6 or more digits){hint}")
    parts = [p for p in re.split(r"[\s._-]+", name) if p]
    if len(parts) >= 2 and all(_NAME_PART.match(p) for p in parts):
        raise ConfigError(f"participant {name!r} looks like a full name{hint}")
    if not _PLAIN.match(name):
        raise ConfigError(
            f"participant pseudonym {name!r} may hold only letters, digits, '_', '.', '-' "
            f"(at most 40, starting with a letter or digit){hint}"
        )
    return name


def folder_safe(name: str) -> str:
    """``name`` with every character that is not a letter, digit, ``_ . -`` replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name).strip("._") or "participant"
