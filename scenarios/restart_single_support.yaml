name: restart_single_support
description: >
  Walking at 100 steps/min; the brake logic restarts at 2.0 s, in the middle of the right swing
  (left single support). From the restart both knees are locked (restart fault) until both
  feet's contacts are debounced again (2.02 s) and have stayed consistent for recovery_time
  (2.52 s); by then the left foot has lifted off and the right is in stance, so the logic
  recovers straight into right stance with the left knee free, and the gait goes on.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 6, first: left}
  - stand: {start: 4.72, duration: 0.5}
  - restart: {t: 2.0}
expect:
  - {t: 1.75, right: unlocked, phase: left_stance, until: 1.995}
  - {t: 2.0, within: 0.01, fault: restart}
  - {t: 2.0, within: 0.01, left: locked, right: locked, phase: safe, until: 2.515}
  - {t: 2.02, within: 0.51, event: recovered}
  - {t: 2.52, within: 0.01, left: unlocked, right: locked, phase: right_stance, until: 2.8}
  - {t: 2.8, within: 0.02, left: locked}
  - {t: 2.92, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 3.4}
  - {t: 2.0, until: 5.2, fault: any, count: 1}
