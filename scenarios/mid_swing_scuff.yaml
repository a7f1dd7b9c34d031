name: mid_swing_scuff
description: >
  Walking at 100 steps/min with three scuffs of the swing foot, none of which is a touchdown:
  (a) left foot 150 N for 30 ms at 1.25 s, only 0.14 s after its liftoff (reaches contact, but
  before min_swing_time); (b) right foot 200 N for 10 ms at 1.95 s (shorter than the debounce);
  (c) left foot 60 N for 100 ms at 2.55 s (below load_on). Each time the swing knee locks at
  once (a loaded foot's knee is never free), the phase stays single support, a scuff_rejected
  event follows when the foot is clear again (debounce after the load ends) and the knee unlocks
  then; the real touchdowns are unaffected; no fault.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left}
  - stand: {start: 3.52, duration: 0.5}
  - set: {leg: left, start: 1.25, end: 1.28, load: 150}
  - set: {leg: right, start: 1.95, end: 1.96, load: 200}
  - set: {leg: left, start: 2.55, end: 2.65, load: 60}
expect:
  # (a) contact before the minimum swing time
  - {t: 1.25, within: 0.01, left: locked, right: locked, phase: right_stance, until: 1.295}
  - {t: 1.28, within: 0.03, event: scuff_rejected, leg: left}
  - {t: 1.28, within: 0.03, left: unlocked, phase: right_stance, until: 1.6}
  # (b) shorter than the debounce
  - {t: 1.95, within: 0.01, left: locked, right: locked, phase: left_stance, until: 1.975}
  - {t: 1.96, within: 0.03, event: scuff_rejected, leg: right}
  - {t: 1.96, within: 0.03, right: unlocked, phase: left_stance, until: 2.2}
  # (c) below load_on
  - {t: 2.55, within: 0.01, left: locked, right: locked, phase: right_stance, until: 2.665}
  - {t: 2.65, within: 0.03, event: scuff_rejected, leg: left}
  - {t: 2.65, within: 0.03, left: unlocked, phase: right_stance, until: 2.8}
  # no false touchdowns, the real ones are kept
  - {t: 1.2, until: 1.59, event: touchdown, count: 0}
  - {t: 1.8, until: 2.19, event: touchdown, count: 0}
  - {t: 2.4, until: 2.79, event: touchdown, count: 0}
  - {t: 0.6, until: 4.0, event: touchdown, count: 4}
  - {t: 0.6, until: 4.0, event: scuff_rejected, count: 3}
  - {t: 0.6, until: 4.0, fault: any, count: 0}
