"""Link faults the host injects into what it sends, frame by frame, at configured rates (seeded).

Per frame, in this order, each with its own probability: drop it; delay it by 1 .. ``delay_max`` lockstep
steps (it is sent at the start of a later step, after the tick it belongs to has run: late); flip one
bit (the CRC breaks); truncate it (the framer then reads into what follows); send it twice; put 1-16
random bytes after it. ``outage`` (t0, t1): every sensor message of the ticks in [t0, t1) s is dropped
and only the clock (MBD_TICK) gets through, the case of a sensor link that dies while the flight computer
still runs. Every injection is counted.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from mbd.core.errors import ModelError, unknown_key

KINDS = ("drop", "delay", "corrupt", "truncate", "duplicate", "garbage")


@dataclass(frozen=True)
class LinkFaults:
    drop: float = 0.0
    delay: float = 0.0
    corrupt: float = 0.0
    truncate: float = 0.0
    duplicate: float = 0.0
    garbage: float = 0.0
    delay_max: int = 3          # lockstep steps
    outage: tuple[float, float] | None = None   # [t0, t1) s: sensor messages dropped, the clock kept
    seed: int = 0

    @property
    def any(self) -> bool:
        return any(getattr(self, k) > 0 for k in KINDS)

    @staticmethod
    def parse(text: str | None, seed: int = 0) -> "LinkFaults":
        """``kind=rate,...`` (``all=rate`` sets every kind); a bad key or a rate outside [0, 1] is refused."""
        vals: dict = {}
        for part in filter(None, (text or "").split(",")):
            key, _, v = part.partition("=")
            key = key.strip()
            if key not in KINDS + ("all", "delay_max", "outage"):
                raise unknown_key("--faults", key, KINDS + ("all", "delay_max", "outage"))
            if key == "outage":
                try:
                    t0, t1 = (float(x) for x in v.split(":"))
                except ValueError:
                    raise ModelError(f"--faults: outage = '{v}'; allowed: T0:T1 in seconds, 0 <= T0 < T1") from None
                if not 0.0 <= t0 < t1:
                    raise ModelError(f"--faults: outage = '{v}'; allowed: T0:T1 in seconds, 0 <= T0 < T1")
                vals[key] = (t0, t1)
                continue
            try:
                x = float(v)
            except ValueError:
                raise ModelError(f"--faults: {key} = '{v}' is not a number") from None
            if key == "delay_max":
                if not (1 <= x <= 100 and x == int(x)):   # range first: int() of inf or NaN raises
                    raise ModelError(f"--faults: delay_max = {v}; allowed: a whole number of steps in 1 .. 100")
                vals[key] = int(x)
                continue
            if not 0.0 <= x <= 1.0:
                raise ModelError(f"--faults: {key} = {v}; allowed: a rate in [0, 1]")
            for k in (KINDS if key == "all" else (key,)):
                vals[k] = x
        return LinkFaults(**vals, seed=seed)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["outage"] = list(self.outage) if self.outage else None
        return d


class Injector:
    def __init__(self, cfg: LinkFaults):
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.held: list[tuple[int, bytes]] = []      # (step to send it at, frame)
        self.counts = {k: 0 for k in KINDS}
        self.counts["garbage_bytes"] = 0
        self.counts["outage"] = 0
        self.frames = 0

    def step(self, i: int, frames: list[bytes], t_s: float = 0.0) -> bytes:
        """The bytes of lockstep step ``i`` (its tick at ``t_s``; the last frame is the clock): frames
        delayed to this step, then this step's frames."""
        out = [f for s, f in self.held if s == i]
        self.held = [(s, f) for s, f in self.held if s != i]
        c, rng = self.cfg, self.rng
        if c.outage and c.outage[0] <= t_s < c.outage[1] and frames:
            self.counts["outage"] += len(frames) - 1
            self.frames += len(frames) - 1
            frames = frames[-1:]
        for f in frames:
            self.frames += 1
            if not c.any:
                out.append(f)
                continue
            u = rng.random(len(KINDS))
            if u[0] < c.drop:
                self.counts["drop"] += 1
                continue
            if u[1] < c.delay:
                self.counts["delay"] += 1
                self.held.append((i + int(rng.integers(1, c.delay_max + 1)), f))
                continue
            if u[2] < c.corrupt:
                self.counts["corrupt"] += 1
                b = bytearray(f)
                bit = int(rng.integers(0, 8 * len(b)))
                b[bit // 8] ^= 1 << (bit % 8)
                f = bytes(b)
            if u[3] < c.truncate:
                self.counts["truncate"] += 1
                f = f[:int(rng.integers(1, len(f)))]
            out.append(f)
            if u[4] < c.duplicate:
                self.counts["duplicate"] += 1
                out.append(f)
            if u[5] < c.garbage:
                self.counts["garbage"] += 1
                junk = rng.integers(0, 256, int(rng.integers(1, 17)), dtype=np.uint8).tobytes()
                self.counts["garbage_bytes"] += len(junk)
                out.append(junk)
        return b"".join(out)
