name: dropout_one_foot
description: >
  Walking at 100 steps/min; the left (stance) foot's sensor falls silent for 0.3 s from 2.0 s,
  mid single support. Within stale_timeout (50 ms) plus one sample both knees lock (the right
  swing knee too: the fail-safe state) with a stale fault on the left foot; they stay locked while
  the data is missing and until the contact pattern has been consistent again for recovery_time
  (0.5 s after the left foot's first debounced state at 2.335 s); then the gait resumes: the right
  knee swings free in the next right swing.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 6, first: left}
  - stand: {start: 4.72, duration: 0.5}
  - drop: {leg: left, start: 2.0, end: 2.3}
expect:
  - {t: 1.75, right: unlocked, phase: left_stance, until: 1.995}
  - {t: 2.0, within: 0.06, fault: stale, leg: left}
  - {t: 2.0, within: 0.06, left: locked, right: locked, phase: safe, until: 2.83}
  - {t: 2.3, within: 0.6, event: recovered}
  - {t: 2.0, until: 2.8, event: recovered, count: 0}
  - {t: 2.92, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 3.4}
  - {t: 3.4, within: 0.08, phase: double_support, until: 3.52}
  - {t: 2.0, until: 5.2, fault: any, count: 1}
