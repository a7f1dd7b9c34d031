name: early_contact_stumble
description: >
  Walking at 100 steps/min with two early (stumble) contacts of the swing foot. (a) The right
  foot lands hard (300 N) at 1.80 s, 0.085 s after its liftoff, and stays loaded: its knee locks
  at once and stays locked; the contact is accepted as a touchdown only once min_swing_time
  (0.2 s) has passed since the liftoff (1.915 s); double support follows and the gait continues.
  (b) The left foot lands early (400 N) at 2.42 s and the user moves onto it: the right stance
  foot is unloaded from 2.45 s. When the right foot lifts off (debounced, 2.47 s) while the left
  is in contact, the dwell is waived: touchdown of the left, liftoff of the right, left stance, and
  the right knee swings free; no fault, no scuff event.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left}
  - stand: {start: 3.52, duration: 0.5}
  - set: {leg: right, start: 1.80, end: 2.25, load: 300}
  - set: {leg: left, start: 2.42, end: 2.85, load: 400}
  - set: {leg: right, start: 2.45, end: 2.92, load: 0}
expect:
  # (a) early contact that stays: lock now, touchdown after the dwell
  - {t: 1.75, right: unlocked, phase: left_stance, until: 1.795}
  - {t: 1.80, within: 0.01, right: locked, until: 2.32}
  - {t: 1.80, until: 1.91, event: touchdown, count: 0}
  - {t: 1.91, within: 0.01, event: touchdown, leg: right}
  - {t: 1.91, within: 0.01, left: locked, right: locked, phase: double_support, until: 2.32}
  - {t: 2.32, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 2.415}
  # (b) early contact, then the stance foot lifts: dwell waived
  - {t: 2.42, within: 0.01, left: locked, until: 3.5}
  - {t: 2.45, within: 0.03, event: touchdown, leg: left}
  - {t: 2.45, within: 0.03, event: liftoff, leg: right}
  - {t: 2.45, within: 0.03, left: locked, right: unlocked, phase: left_stance, until: 3.4}
  - {t: 0.6, until: 4.0, event: scuff_rejected, count: 0}
  - {t: 0.6, until: 4.0, fault: any, count: 0}
