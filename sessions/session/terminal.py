"""The operator's terminal: progress, instructed touch, live posterior bars, current face emotion.

``TerminalUI`` implements the runner's view hooks (``sessions.session.runner.NullUI``). On a terminal it
draws a ``rich`` live panel, redrawn at most ``refresh_hz`` times a second so that an
as-fast-as-possible session is not slowed by drawing; elsewhere (a pipe, a log file) it prints one
line per trial; ``quiet`` prints nothing. ``KeyboardControl`` reads single keys from a terminal's
stdin: ``p`` or space pauses / resumes, ``q`` aborts (SIGINT/SIGTERM abort too, see the runner),
``d`` or Enter ends a data-collection trial ("done"), ``e`` ends a free session (completed), and
the label keys (``LABEL_KEYS``: 1-4 the touches in ``TOUCH_CLASSES`` order, 5 other, 0 none) record
the operator's live label of what the participant does. A free session's panel shows the running
decisions (the last ``RECENT`` of them, the counts per touch) and the live label instead of a trial plan.
"""

from __future__ import annotations

import contextlib
import os
import select
import sys
import threading
import time
from collections import deque

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from perception.constants import TOUCH_CLASSES
from perception.events import NO_LABEL, OTHER_LABEL

_BAR = 28
#: The operator's live label keys: the four touches, other, none (the touch is over).
LABEL_KEYS: dict[str, str] = {
    **{str(i + 1): c for i, c in enumerate(TOUCH_CLASSES)},
    "5": OTHER_LABEL,
    "0": NO_LABEL,
}
#: Decisions listed in a free session's panel.
RECENT = 8


def _bar(p: float, threshold: float) -> Text:
    """A posterior bar with the threshold marked (``|``)."""
    filled = int(round(p * _BAR))
    mark = min(_BAR - 1, int(round(threshold * _BAR)))
    text = Text()
    for i in range(_BAR):
        ch = "█" if i < filled else ("|" if i == mark else "·")
        style = ("green" if p > threshold else "cyan") if i < filled else ("yellow" if i == mark else "grey37")
        text.append(ch, style=style)
    return text


class TerminalUI:
    """Progress display of a running session (see module docstring).

    Args:
        console: where to draw (default: a ``rich`` console on stderr, so ``--json`` keeps stdout clean).
        quiet: draw nothing.
        live: force the live panel on/off (default: on when the console is a terminal).
        refresh_hz: redraws per second at most.
        title: shown in the panel header (session id, participant).
    """

    def __init__(
        self,
        console: Console | None = None,
        quiet: bool = False,
        live: bool | None = None,
        refresh_hz: float = 8.0,
        title: str = "",
    ):
        self.console = console or Console(stderr=True)
        self.quiet = quiet
        self.live_mode = (self.console.is_terminal if live is None else live) and not quiet
        self.period = 1.0 / refresh_hz
        self.title = title
        self.n_total = 0
        self.index = 0
        self.spec = None
        self.probs = [1.0 / len(TOUCH_CLASSES)] * len(TOUCH_CLASSES)
        self.step = 0
        self.emotion = "neutral"
        self.is_paused = False
        self.scores: dict[float, list[int]] = {}  # threshold -> [correct, done, forced]
        self.last = None
        self.free = False
        self.duration_s = None
        self.t = None
        self.recent: deque = deque(maxlen=RECENT)
        self.decided = {c: 0 for c in TOUCH_CLASSES}
        self.live_label = None
        self._live: Live | None = None
        self._drawn = 0.0

    # -- runner hooks -----------------------------------------------------------------------
    def session_started(self, n_total, n_done, protocol) -> None:
        self.n_total, self.index = n_total, n_done
        self.collecting = not getattr(protocol, "decides", True)
        self.free = bool(getattr(protocol, "is_free", False))
        self.duration_s = getattr(protocol, "duration_s", None)
        if self.live_mode:
            self._live = Live(self._render(), console=self.console, auto_refresh=False, transient=False)
            self._live.start()

    def trial_started(self, spec, index) -> None:
        self.spec, self.index, self.step = spec, index, 0
        self.probs = [1.0 / len(TOUCH_CLASSES)] * len(TOUCH_CLASSES)
        self._draw()

    def posterior(self, update) -> None:
        self.probs = [float(p) for p in update.posterior]
        self.step = update.step
        self._draw()

    def face(self, emotion) -> None:
        self.emotion = emotion

    def trial_ended(self, end) -> None:
        score = self.scores.setdefault(end.threshold, [0, 0, 0])
        score[0] += bool(end.correct)
        score[1] += 1
        score[2] += bool(end.forced)
        self.last = end
        if self.free:
            self.recent.append(end)
            if end.decided is not None:
                self.decided[end.decided] = self.decided.get(end.decided, 0) + 1
        if self.quiet:
            return
        if self._live is None and self.free:
            what = f"decided {end.decided}" if end.decided else "undecided"
            self.console.print(
                f"decision {end.trial} at {end.t:.1f} s: {what} (confidence {end.confidence:.2f}, "
                f"{end.contacts_used} contacts)  face {end.emotion}",
                highlight=False,
                soft_wrap=True,
            )
        elif self._live is None:
            mark = "forced" if end.forced else ("ok" if end.correct else "wrong")
            self.console.print(
                f"trial {self.index}{f'/{self.n_total}' if self.n_total else ''}  threshold {end.threshold:g}  instructed {end.instructed}"
                f"  decided {end.decided or '-'}  ({mark}, {end.contacts_used} contacts, "
                f"confidence {end.confidence:.2f})  face {end.emotion}",
                highlight=False,
                soft_wrap=True,
            )
        self._draw(force=True)

    def paused(self, paused) -> None:
        self.is_paused = paused
        if not self.quiet and self._live is None:
            self.console.print("session paused (p to resume)" if paused else "session resumed")
        self._draw(force=True)

    def tick(self, t) -> None:
        self.t = t
        self._draw()

    def label(self, mark) -> None:
        """The operator's live label (``OperatorLabel``)."""
        self.live_label = mark
        if not self.quiet and self._live is None:
            self.console.print(f"label at {mark.t:.1f} s: {mark.label}", highlight=False)
        self._draw(force=True)

    def note(self, text: str) -> None:
        """One line for the operator outside the progress panel (e.g. what closing is waiting for)."""
        if not self.quiet:
            self.console.print(text, markup=False, highlight=False)

    def close(self) -> None:
        if self._live is not None:
            self._live.update(self._render(), refresh=True)
            self._live.stop()
            self._live = None

    # -- drawing ------------------------------------------------------------------------------
    def _draw(self, force: bool = False) -> None:
        if self._live is None:
            return
        now = time.monotonic()
        if force or now - self._drawn >= self.period:
            self._drawn = now
            self._live.update(self._render(), refresh=True)

    def _render_free(self):
        spec = self.spec
        clock = "-" if self.t is None else f"{self.t:.1f}"
        head = Text(
            f"free session   t {clock}" + (f" / {self.duration_s:g} s" if self.duration_s else " s"), style="bold"
        )
        head.append(f"   decisions {sum(self.decided.values())}   contacts in the belief {self.step}")
        if self.is_paused:
            head.append("   PAUSED", style="bold yellow")
        bars = Table.grid(padding=(0, 1))
        th = spec.threshold if spec else 1.0
        for name, p in zip(TOUCH_CLASSES, self.probs):
            bars.add_row(f"{name:>6}", _bar(p, th), f"{p:5.2f}", f"{self.decided.get(name, 0)} decided")
        recent = Table("window", "t (s)", "decided", "confidence", "contacts", "face", box=None, padding=(0, 1))
        for end in self.recent:
            recent.add_row(
                str(end.trial),
                f"{end.t:.1f}",
                end.decided or "-",
                f"{end.confidence:.2f}",
                str(end.contacts_used),
                end.emotion,
            )
        face = Text("face: ")
        face.append(self.emotion, style="bold")
        mark = self.live_label
        face.append("   live label: ")
        face.append("-" if mark is None else f"{mark.label} (since {mark.t:.1f} s)", style="bold magenta")
        keys = Text(
            "labels: "
            + "  ".join(f"{k} {v}" for k, v in LABEL_KEYS.items())
            + "   e: end session   p / space: pause-resume   q or Ctrl-C: abort (resumable)",
            style="dim",
        )
        return Panel(Group(head, bars, recent, face, keys), title=self.title or "touch-emotion free session")

    def _render(self):
        if self.free:
            return self._render_free()
        spec = self.spec
        head = Text(f"trial {self.index}" + (f" of {self.n_total}" if self.n_total else ""), style="bold")
        if spec is not None:
            head.append(f"   threshold {spec.threshold:g}   contacts {self.step}")
        if self.is_paused:
            head.append("   PAUSED", style="bold yellow")
        touch = Text("instructed touch: ")
        touch.append((spec.instructed or "-").upper() if spec else "-", style="bold magenta")
        bars = Table.grid(padding=(0, 1))
        th = spec.threshold if spec else 1.0
        for name, p in zip(TOUCH_CLASSES, self.probs):
            bars.add_row(f"{name:>6}", _bar(p, th), f"{p:5.2f}")
        face = Text("face: ")
        face.append(self.emotion, style="bold")
        score = Text()
        for t, (ok, n, forced) in sorted(self.scores.items()):
            score.append(f"{t:g}: {ok}/{n} correct, {forced} forced   ")
        done = "   d / Enter: touch done" if getattr(self, "collecting", False) else ""
        keys = Text(
            f"p / space: pause-resume   q or Ctrl-C: abort (resumable){done}   live labels: 1-4 touch, 5 other, 0 none",
            style="dim",
        )
        return Panel(Group(head, touch, bars, face, score, keys), title=self.title or "touch-emotion session")


class KeyboardControl:
    """Single-key control of a session from a terminal's stdin (no-op when stdin is not a terminal)."""

    def __init__(self, control, stream=None):
        self.control = control
        self.stream = stream or sys.stdin
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._saved = None

    def __enter__(self):
        try:
            fd = self.stream.fileno()
            if not os.isatty(fd):
                return self
            import termios  # POSIX only
            import tty

            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        except (OSError, ValueError, AttributeError, ImportError):
            return self
        self._thread = threading.Thread(target=self._loop, args=(fd,), daemon=True, name="keyboard")
        self._thread.start()
        return self

    def _loop(self, fd: int) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if not ready:
                continue
            ch = os.read(fd, 1).decode(errors="ignore").lower()
            if ch in ("p", " "):
                self.control.toggle_pause()
            elif ch == "q":
                self.control.abort("aborted from the keyboard")
            elif ch in ("d", "\r", "\n"):
                self.control.request_done()  # a collection trial's "done" (ignored when deciding)
            elif ch == "e":
                self.control.request_end()  # a free session's end (ignored by a protocol session)
            elif ch in LABEL_KEYS:
                self.control.label(LABEL_KEYS[ch], ch)

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._saved is not None:
            import termios

            with contextlib.suppress(OSError):
                termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
        return False
