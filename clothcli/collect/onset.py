"""When the fingers meet the cloth, judged from the gripper's force reading as it arrives.

A gripper's force is an estimate (the WSG 50's from its motor current, the 2F-85's in steps of a few
newtons) with an offset left after the tare and ripple on every reading. A fixed threshold a little above
zero fires on that noise during the free travel, and the recording then starts frames before the cloth is
touched (the paper keeps the 10-25 frames from contact to the stop). So the onset is a reading above
everything the free travel showed (its highest reading, after its first few) by the threshold, held for
`confirm` readings in a row: ripple and a quantised reading's occasional step are what the free travel
shows, a rising force is not.
"""

from __future__ import annotations

from dataclasses import dataclass, field

MIN_FREE_READINGS = 3  # the first readings only show the noise; a contact among them raises the bar a little


@dataclass
class ContactOnset:
    threshold_n: float  # the least force rise over the free travel's level that can be contact
    confirm: int = 2  # readings in a row above the level that make it contact
    free_n: list[float] = field(default_factory=list)  # readings of the free travel so far
    streak_n: list[float] = field(default_factory=list)  # readings above the bar in a row, not yet confirmed
    touching: bool = False

    def bar_n(self) -> float:
        """The reading a contact must exceed now: the free travel's highest, plus the threshold."""
        return max(self.free_n, default=0.0) + self.threshold_n

    def update(self, force_n: float, blocked: bool = False) -> bool:
        """Feed one reading; True from the first reading of a confirmed contact on (or once blocked)."""
        if self.touching:
            return True
        if blocked:
            self.touching = True
        elif len(self.free_n) >= MIN_FREE_READINGS and force_n > self.bar_n():
            self.streak_n.append(float(force_n))
            self.touching = len(self.streak_n) >= self.confirm
        else:  # a streak that fell back was the free travel's noise: the bar learns it
            self.free_n.extend([*self.streak_n, float(force_n)])
            self.streak_n.clear()
        return self.touching
