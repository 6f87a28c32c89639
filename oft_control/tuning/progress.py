"""Progress of `oft tune` on stderr, in the style of `oft_control.progress`: a tqdm bar on a
terminal, otherwise a line ``tune: 24/200 trials done, 41 s elapsed, ETA 5 min, best 1.23``
at start, at most every `interval_s` seconds, and at the end."""

from __future__ import annotations

import time

from ..progress import Progress, _duration


class TuneProgress(Progress):
    """Trials done out of `total` (`done` of them by an earlier, resumed run) and the best
    objective so far."""

    def __init__(self, total: int, done: int = 0, best: float | None = None,
                 enabled: bool | None = None, stream=None, interval_s: float = 10.0,
                 terminal: bool | None = None) -> None:
        self.resumed, self.best = done, best
        super().__init__(total, enabled=enabled and done < total if enabled is not None
                         else done < total, stream=stream, interval_s=interval_s,
                         terminal=terminal, initial=done, desc="tune", unit="trial")

    def line(self) -> str:
        """The log line of the current state."""
        elapsed = time.perf_counter() - self.start
        text = f"tune: {self.done}/{self.total} trials done, {_duration(elapsed)} elapsed"
        new = self.done - self.resumed
        if new > 0 and self.done < self.total:
            text += f", ETA {_duration(elapsed / new * (self.total - self.done))}"
        if self.best is not None:
            text += f", best {self.best:.4g}"
        return text

    def trial_done(self, best: float | None = None) -> None:
        """One more trial finished; `best`: the best objective so far (`Progress.step`, whose
        label is a run id, is not overridden: a trial has a score instead)."""
        self.best = best
        self.step(f"best {best:.4g}" if best is not None else "")
