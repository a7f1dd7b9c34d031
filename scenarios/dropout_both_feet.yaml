name: dropout_both_feet
description: >
  Walking at 100 steps/min; both foot sensors fall silent for 0.3 s from 2.0 s, mid single support
  (left stance). With no message at all the staleness timer alone must notice: within
  stale_timeout (50 ms) plus one timer period both knees lock with one stale fault naming both
  feet; they stay locked until the data has been back and consistent for recovery_time; then the
  gait resumes.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 6, first: left}
  - stand: {start: 4.72, duration: 0.5}
  - drop: {leg: both, start: 2.0, end: 2.3}
expect:
  - {t: 1.75, right: unlocked, phase: left_stance, until: 1.995}
  - {t: 2.0, within: 0.07, fault: stale}
  - {t: 2.0, within: 0.07, left: locked, right: locked, phase: safe, until: 2.83}
  - {t: 2.3, within: 0.6, event: recovered}
  - {t: 2.0, until: 2.8, event: recovered, count: 0}
  - {t: 2.92, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 3.4}
  - {t: 2.0, until: 5.2, fault: any, count: 1}
