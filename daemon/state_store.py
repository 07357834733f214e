"""The navigation state kept across restarts, in the daemon's state directory (DESIGN.md 4.2).

Written atomically (a temporary file, fsync, rename) once a second by the status thread from
the snapshot the fusion thread took, and once more at stop; read once at start. The file is
JSON: ``{"boot_id": ..., "state": <fusion.navstate.SavedState>}``.

Freshness rules at start (the reason for ignoring a file is logged and shown in the status):

- a file that cannot be read, is not JSON, is not an aided-ins navigation state, or fails any
  of the state's own checks (``SavedState.from_dict``) is ignored;
- a state saved in another filter mode is ignored;
- on the same boot (the monotonic clock the samples use goes on), a state saved while moving
  is the prior of a restart on the road if it is at most ``max_moving_age_s`` old, and a
  state saved at rest the prior of a parked restart if it is at most ``max_parked_age_s``
  old; on another boot only a parked state can be used (the time between is not known
  exactly), at most ``max_parked_age_s`` old by the wall clock;
- whatever the file says, the data decide at start: a parked state needs the encoders to show
  the truck did not move and the accelerometers its saved tilt (``fusion.start``).

A state directory that cannot be written is reported in the status, never fatal.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from fusion.navstate import Prior, SavedState

log = logging.getLogger(__name__)

FILE_NAME = "navigation-state.json"
MAX_BYTES = 1 << 20


def boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


class StateStore:
    def __init__(self, directory: Path, max_moving_age_s: float, max_parked_age_s: float
                 ) -> None:
        self.path = Path(directory) / FILE_NAME
        self.max_moving_age_s = max_moving_age_s
        self.max_parked_age_s = max_parked_age_s
        self.boot = boot_id()
        self.error: str | None = None
        self.writes = 0
        self.read_result = "not read"

    def write(self, state: SavedState) -> bool:
        """Replace the file with ``state`` (never a half-written file); False on failure."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            data = json.dumps({"boot_id": self.boot, "state": state.as_dict()}).encode()
            with tmp.open("wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            if self.error is None:
                log.warning("cannot save the navigation state in %s: %s", self.path.parent,
                            exc.strerror or exc)
            self.error = f"cannot save the navigation state: {exc.strerror or exc}"
            return False
        self.error = None
        self.writes += 1
        return True

    def read(self, mode: str, now_t: float, now_utc: float) -> Prior | None:
        """The saved state as a prior, or None (the reason in :attr:`read_result`).
        ``now_t``: the samples' clock now (device time on the bench)."""
        prior, why = self._read(mode, now_t, now_utc)
        self.read_result = why
        if prior is None:
            if why != "no saved state":
                log.warning("saved navigation state ignored: %s", why)
        else:
            log.info("saved navigation state: %s", why)
        return prior

    def _read(self, mode: str, now_t: float, now_utc: float) -> tuple[Prior | None, str]:
        try:
            with self.path.open("rb") as f:
                raw = f.read(MAX_BYTES + 1)
        except FileNotFoundError:
            return None, "no saved state"
        except OSError as exc:
            return None, f"{self.path}: cannot read: {exc.strerror or exc}"
        if len(raw) > MAX_BYTES:
            return None, f"{self.path}: larger than {MAX_BYTES} bytes"
        try:
            obj = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            return None, f"{self.path}: not JSON ({exc})"
        if not isinstance(obj, dict) or set(obj) != {"boot_id", "state"}:
            return None, f"{self.path}: not an aided-ins state file"
        try:
            state = SavedState.from_dict(obj["state"])
        except ValueError as exc:
            return None, f"{self.path}: {exc}"
        if state.mode != mode:
            return None, f"saved in {state.mode} mode, running {mode}"
        same_boot = bool(self.boot) and obj["boot_id"] == self.boot
        if same_boot:
            age = now_t - state.t
            if age < 0.0:
                return None, f"saved {-age:.1f} s in the future"
            limit = self.max_parked_age_s if state.at_rest else self.max_moving_age_s
            if age > limit:
                return None, (f"{age:.1f} s old while {'parked' if state.at_rest else 'moving'}"
                              f" (at most {limit:g} s)")
            return Prior(state, age), (f"{age:.1f} s old, saved "
                                       f"{'parked' if state.at_rest else 'moving'}")
        if not state.at_rest:
            return None, "saved while moving on another boot"
        age = now_utc - state.utc
        if not 0.0 <= age <= self.max_parked_age_s:
            return None, (f"saved {age:.0f} s ago on another boot (at most "
                          f"{self.max_parked_age_s:g} s)")
        return Prior(state, None), f"saved parked {age:.0f} s ago on another boot"
