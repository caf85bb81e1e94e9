"""Study progress: a one-line bar (done / failed / running, rate, ETA) on a terminal, one plain
line per finished job otherwise."""

from __future__ import annotations

import sys
import time

BAR_WIDTH = 28


class StudyProgress:
    """A run_study `progress` callback writing to `stream` (default stderr)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        self.first_done = None

    def __call__(self, event: str, record, counts: dict) -> None:
        if event == "note":
            self._line(f"batch: {counts['note']}")
            return
        if self.first_done is None:
            self.first_done = counts["done"] + counts["failed"] - 1
        total, done, failed = counts["total"], counts["done"], counts["failed"]
        elapsed = time.perf_counter() - self.start
        ran = done + failed - self.first_done
        rate = ran / elapsed if elapsed > 0 else 0.0
        left = total - done - failed
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        if self.tty:
            filled = int(BAR_WIDTH * (done + failed) / total) if total else BAR_WIDTH
            bar = "#" * filled + "-" * (BAR_WIDTH - filled)
            self.stream.write(
                f"\r[{bar}] {done} done, {failed} failed, {counts['running']} running, "
                f"{rate * 60:.1f} jobs/min, ETA {eta}   "
            )
            if left == 0:
                self.stream.write("\n")
            self.stream.flush()
            return
        error = f": {record['error']}" if record.get("error") else ""
        self._line(
            f"batch: [{done + failed}/{total}] job {record['index']} {record['id']} "
            f"{record['state']} {record['status']}{error} ({done} done, {failed} failed, "
            f"ETA {eta})"
        )

    def _line(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r")
        print(text, file=self.stream, flush=True)
