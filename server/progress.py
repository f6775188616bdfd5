"""Progress on a terminal: a tqdm bar on a TTY, plain lines (every ~10%) otherwise."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, desc: str, unit: str = "ep", stream=None):
        self.stream = stream or sys.stderr
        self.total, self.desc, self.unit = max(1, total), desc, unit
        self.done = 0
        self.t0 = time.monotonic()
        self._next_line = 0.0
        self.bar = None
        if self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream, dynamic_ncols=True)

    def update(self, n: int, **postfix) -> None:
        self.done = min(self.total, self.done + n)
        if self.bar is not None:
            self.bar.update(n)
            if postfix:
                self.bar.set_postfix({k: f"{v:.3g}" if isinstance(v, float) else v for k, v in postfix.items()})
            return
        frac = self.done / self.total
        if frac >= self._next_line or self.done == self.total:
            extra = " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in postfix.items())
            el = time.monotonic() - self.t0
            print(f"{self.desc}: {self.done}/{self.total} {self.unit} ({frac:.0%}, {el:.1f}s) {extra}".rstrip(),
                  file=self.stream, flush=True)
            self._next_line = frac + 0.1

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
