"""The firmware's MAVLink 2 signing, with PX4's semantics (PX4's MavlinkSignControl; interfaces.mavlink_signing).

- The key lives in a key file (``vehicle-fw --signing-key FILE``: 32-byte key, 8-byte timestamp, mode 0600). No
  file, or an all-zero one: signing is off and every message is accepted, as on a PX4 never given a key.
- SETUP_SIGNING provisions it: the key and initial timestamp are taken and the file written (all zeros turns
  signing off). Once a key is set, a SETUP_SIGNING must itself be signed with it, like every other message.
- With a key, MAV_SIGN_CFG says what is refused: 0 nothing (unsigned accepted, outgoing still signed), 1 unsigned
  messages on every link but USB — this firmware has only UDP links, so every link — and 2 on every link. PX4's
  short list (RADIO_STATUS, ADSB_VEHICLE, COLLISION) is accepted unsigned regardless. Wrongly signed messages and
  replays (a timestamp not newer than its stream's last) are always refused. Refusals are counted by reason
  (the stats file's ``signing``) and the first of each reason per sender is logged.
- Everything the firmware sends is signed while a key is set; the timestamp reached is written back to the key
  file when the firmware stops, so a restart never reuses one.

The HIL link to the world is not signed, by design: it never leaves the machine (the world binds loopback), and a
SHA-256 per 800 Hz step on both sides would cost more than the step itself.
"""

from __future__ import annotations

import logging
from pathlib import Path

from interfaces import mavlink_signing as ms

log = logging.getLogger("vehicle_fw.signing")

SIGN_OPTIONAL, SIGN_NON_USB, SIGN_ALWAYS = 0, 1, 2  # MAV_SIGN_CFG


class LinkSigning:
    def __init__(self, key_file: Path | None, mode: int = SIGN_NON_USB):
        """``key_file``: where the key is kept (read now if it exists; SigningError if it is malformed)."""
        self.key_file = key_file
        self.mode = mode
        self.verifier: ms.Verifier | None = None
        self.signer: ms.Signer | None = None
        self._logged: set[tuple[str, ms.Verdict]] = set()
        self.refused = dict.fromkeys((ms.Verdict.UNSIGNED, ms.Verdict.BAD_SIGNATURE, ms.Verdict.REPLAY,
                                      ms.Verdict.MALFORMED), 0)  # fmt: skip
        if key_file is not None and Path(key_file).exists():
            stored = ms.read_key_file(key_file)
            if stored is not None:
                self._use(*stored)

    @property
    def active(self) -> bool:
        return self.verifier is not None

    def _use(self, key: bytes, timestamp: int) -> None:
        self.verifier = ms.Verifier(key, timestamp, accept_unsigned=self.mode == SIGN_OPTIONAL)
        self.signer = ms.Signer(key, 0, timestamp)

    def setup(self, key: bytes, timestamp: int) -> None:
        """SETUP_SIGNING: a new key (all zeros: signing off), kept in the key file."""
        if not any(key) and timestamp == 0:
            self.verifier = self.signer = None
            log.warning("signing turned off by SETUP_SIGNING")
        else:
            self._use(bytes(key), timestamp)
            log.warning("signing key set by SETUP_SIGNING")
        self.save()

    def accepted(self, datagram: bytes, sender: tuple[str, int]) -> bytes:
        """The frames of ``datagram`` that may be acted on, joined (all of it while signing is off)."""
        if self.verifier is None:
            return datagram
        frames = ms.frames(datagram)
        if frames is None:
            self._refuse(ms.Verdict.MALFORMED, sender)
            return b""
        keep = []
        for frame in frames:
            verdict = self.verifier.check(frame)
            if verdict.accepted:
                keep.append(frame)
            else:
                self._refuse(verdict, sender, ms.msgid_of(frame) if len(frame) >= ms.HEADER_LENGTH else None)
        return b"".join(keep)

    def _refuse(self, verdict: ms.Verdict, sender: tuple[str, int], msgid: int | None = None) -> None:
        self.refused[verdict] += 1
        key = (f"{sender[0]}:{sender[1]}", verdict)
        if key not in self._logged:
            self._logged.add(key)
            log.warning("refused a message (%s, id %s) from %s:%d; further ones from it are only counted",
                        verdict.value, msgid, *sender)  # fmt: skip

    def outgoing(self, datagram: bytes) -> bytes:
        return datagram if self.signer is None else self.signer.datagram(datagram)

    def save(self) -> None:
        """Write the key and the newest timestamp (sent or accepted) to the key file."""
        if self.key_file is None:
            return
        if self.signer is None:
            ms.write_key_file(self.key_file, bytes(ms.KEY_LENGTH), 0)
            return
        timestamp = max(self.signer.timestamp, self.verifier.timestamp)
        ms.write_key_file(self.key_file, self.signer.key, timestamp)

    def summary(self) -> dict:
        return {"active": self.active, "mode": self.mode, "refused": {v.value: n for v, n in self.refused.items()},
                "accepted": self.verifier.summary() if self.verifier else {}}  # fmt: skip
