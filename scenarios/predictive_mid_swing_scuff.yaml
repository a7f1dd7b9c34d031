name: predictive_mid_swing_scuff
description: >
  The predictive policy's walk with the swinging left foot brushing the floor mid-swing (300 N for 40 ms,
  0.22 s into a 0.57 s swing). It is not a touchdown (too early, and the encoders put the ankle far from
  the step length): reported as scuff_rejected once the foot is clear, and it changes no brake: the right
  stance knee stays locked, the left swing knee free until its terminal-swing lock. No fault.
policy: predictive
config: {debounce: 0.01}
plan: {step_length: 0.5, step_duration: 0.6}
samples:
  - stand: {start: 0.0, duration: 1.0, load: 700, encoders: true}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left, encoders: true, double_support: 0.04}
  - set: {leg: left, start: 1.25, end: 1.29, load: 300}
expect:
  - {t: 1.1, left: unlocked, right: locked, phase: right_stance, until: 1.55}
  - {t: 1.25, within: 0.1, event: scuff_rejected, leg: left}
  - {t: 1.6, within: 0.02, left: locked, right: unlocked, phase: left_stance}
  - {t: 1.0, until: 2.5, event: touchdown, count: 2}
  - {t: 0.5, until: 3.42, fault: any, count: 0}
